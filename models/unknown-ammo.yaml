# Unknown ammo: the hand-solved game in which blue does not know red's ammo.
#
# From s blue goes to a or to b (cost 1 in both graphs), then on to the goal:
#   a -> goal costs 1 in calm and 11 in storm;   b -> goal costs 6 in calm and 1 in storm.
# No waiting (no wait_cost), discount 1, the start at s in calm. The graph of the second step
# is the one red picks during the first, so red's only decision is whether to storm then.
# Red has a private type: ammo 0 with probability 1 - q, ammo 1 with probability q (q = 0.25
# here). Blue sees the graph but not the type, and commits to a or b before the storm shows.
# If blue goes to a with probability x, red's storming type storms exactly when x > 1/3, so
#   blue's cost is 7 - 5x (x <= 1/3) or 2 + 10q + (5 - 15q)(1 - x) (x >= 1/3), and
#   V(q) = 2 + min(10q, 10/3): blue goes to a for q <= 1/3 (V = 2 + 10q), and mixes a with
#   probability 1/3 for q >= 1/3 (V = 16/3).
# The full-information values are 2 (ammo 0: blue takes a) and 16/3 (ammo 1). With q = 0.25:
#   value 4.5, value of information 4.5 - (0.75 * 2 + 0.25 * 16/3) = 5/3, and the premium
#   over planning for the worst type 16/3 - 4.5 = 5/6.
name: unknown-ammo
description: >-
  Blue does not know red's ammo (0 with probability 0.75, 1 with probability 0.25): two
  branches, a storm that only the armed type can call; V(q) = 2 + min(10q, 10/3) = 4.5, the
  full-information values 2 and 16/3.
goal: goal
graphs: [calm, storm]
nodes: [s, a, b, goal]
edges:
  - {from: s, to: a, weights: [1, 1]}
  - {from: s, to: b, weights: [1, 1]}
  - {from: a, to: goal, weights: [1, 11]}
  - {from: b, to: goal, weights: [6, 1]}
red:
  moves: complete
  types:
    - {name: unarmed, probability: 0.75, ammo: 0}
    - {name: armed, probability: 0.25, ammo: 1}
robots: 1
start:
  positions: [s]
  graph: calm
discount: 1
