"""PRISM-games and JSON exports.

The PRISM text is read back by a small, independent interpreter of the PRISM-games language
subset it uses (players, constants, bounded int variables, guarded commands with
probabilistic updates and conditional expressions, labels, joint-action reward items) and the
resulting concurrent game is solved by value iteration with ``scipy.optimize.linprog`` stage
games. Agreement with :func:`adgt.solve` shows the export states the same game; the strict
parser shows the text is well-formed in that subset (``docs/export.md`` gives the PRISM-games
command line for a check with the model checker itself).
"""

from __future__ import annotations

import itertools
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

import adgt
from adgt.cli import main
from adgt.export import PRISM_PROPERTY, solution_to_dict, to_prism
from conftest import lp_value

pytestmark = pytest.mark.filterwarnings("ignore::adgt.ModelWarning")

TWO = str(Path(__file__).resolve().parents[1] / "models" / "two-branches.yaml")
TOL = 1e-6


# ---------------------------------------------------------------------- expressions
_TOKEN = re.compile(r"\s*(?:(\d+\.\d*(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+|\d+)|([A-Za-z_]\w*'?)"
                    r"|(<=|>=|!=|=>|[-+*/()<>=!&|?:]))")


def _tokens(text: str) -> list[str]:
    out, pos = [], 0
    text = text.strip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            raise SyntaxError(f"bad token at {text[pos:pos + 20]!r}")
        out.append(m.group(m.lastindex))
        pos = m.end()
    return out


class _Expr:
    """Pratt parser and evaluator of PRISM expressions (the subset adgt writes)."""

    BIN = {"|": 1, "&": 2, "=": 4, "!=": 4, "<": 5, "<=": 5, ">": 5, ">=": 5,
           "+": 6, "-": 6, "*": 7, "/": 7}

    def __init__(self, text: str) -> None:
        self.toks = _tokens(text)
        self.i = 0
        self.tree = self.parse(0)
        if self.i != len(self.toks):
            raise SyntaxError(f"trailing tokens in {text!r}")

    def peek(self):
        return self.toks[self.i] if self.i < len(self.toks) else None

    def take(self, want=None):
        t = self.peek()
        if t is None or (want is not None and t != want):
            raise SyntaxError(f"expected {want!r}, got {t!r}")
        self.i += 1
        return t

    def atom(self):
        t = self.take()
        if t == "(":
            e = self.parse(0)
            self.take(")")
            return e
        if t == "!":
            return ("!", self.atom())
        if t == "-":
            return ("neg", self.atom())
        if re.fullmatch(r"[\d.eE+-]+", t):
            return ("num", float(t) if any(c in t for c in ".eE") else int(t))
        if re.fullmatch(r"[A-Za-z_]\w*", t):
            if t in ("true", "false"):
                return ("num", t == "true")
            return ("var", t)
        raise SyntaxError(f"unexpected {t!r}")

    def parse(self, min_prec):
        left = self.atom()
        while True:
            t = self.peek()
            if t == "?" and min_prec == 0:
                self.take("?")
                a = self.parse(0)
                self.take(":")
                b = self.parse(0)
                left = ("?", left, a, b)
                continue
            if t not in self.BIN or self.BIN[t] < min_prec:
                return left
            prec = self.BIN[t]
            self.take()
            right = self.parse(prec + 1)
            left = (t, left, right)

    def eval(self, env, node=None):
        node = self.tree if node is None else node
        op = node[0]
        if op == "num":
            return node[1]
        if op == "var":
            if node[1] not in env:
                raise NameError(f"unknown identifier {node[1]!r}")
            return env[node[1]]
        if op == "!":
            return not self.eval(env, node[1])
        if op == "neg":
            return -self.eval(env, node[1])
        if op == "?":
            return self.eval(env, node[2]) if self.eval(env, node[1]) else self.eval(env, node[3])
        a, b = self.eval(env, node[1]), self.eval(env, node[2])
        return {"|": lambda: a or b, "&": lambda: a and b, "=": lambda: a == b,
                "!=": lambda: a != b, "<": lambda: a < b, "<=": lambda: a <= b,
                ">": lambda: a > b, ">=": lambda: a >= b, "+": lambda: a + b,
                "-": lambda: a - b, "*": lambda: a * b, "/": lambda: a / b}[op]()


def _split_top(text: str, sep: str) -> list[str]:
    parts, depth, cur = [], 0, ""
    for ch in text:
        depth += ch == "("
        depth -= ch == ")"
        if ch == sep and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    return parts


@dataclass
class _Command:
    action: str
    guard: _Expr
    updates: list  # [(prob expr or None, [(var, expr)])]


@dataclass
class _Csg:
    players: dict = field(default_factory=dict)  # player -> module
    consts: dict = field(default_factory=dict)
    vars: dict = field(default_factory=dict)  # name -> (lo, hi, init)
    modules: dict = field(default_factory=dict)  # module -> [commands]
    labels: dict = field(default_factory=dict)
    rewards: dict = field(default_factory=dict)  # name -> [(actions tuple, guard, value)]


def parse_csg(text: str) -> _Csg:
    """Parse the PRISM-games CSG subset strictly (raises SyntaxError on anything else)."""
    lines = [re.sub(r"//.*", "", ln).strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln]
    if lines[0] != "csg":
        raise SyntaxError("first statement must be the model type csg")
    g = _Csg()
    i = 1
    module = rewards = None
    while i < len(lines):
        ln = lines[i]
        i += 1
        if m := re.fullmatch(r"player (\w+) (\w+) endplayer", ln):
            g.players[m.group(1)] = m.group(2)
        elif m := re.fullmatch(r"const (?:double|int) (\w+) = ([^;]+);", ln):
            g.consts[m.group(1)] = _Expr(m.group(2)).eval({})
        elif m := re.fullmatch(r'label "(\w+)" = ([^;]+);', ln):
            g.labels[m.group(1)] = _Expr(m.group(2))
        elif m := re.fullmatch(r"module (\w+)", ln):
            if module or rewards:
                raise SyntaxError("nested module")
            module = m.group(1)
            g.modules[module] = []
        elif ln == "endmodule":
            module = None
        elif m := re.fullmatch(r'rewards "(\w+)"', ln):
            rewards = m.group(1)
            g.rewards[rewards] = []
        elif ln == "endrewards":
            rewards = None
        elif module and (m := re.fullmatch(r"(\w+) : \[(\d+)\.\.(\d+)\] init (\d+);", ln)):
            lo, hi, init = int(m.group(2)), int(m.group(3)), int(m.group(4))
            if not lo < hi:  # PRISM: "Invalid range (0-0) for variable"
                raise SyntaxError(f"invalid range ({lo}-{hi}): {ln}")
            if not lo <= init <= hi:
                raise SyntaxError(f"init out of range: {ln}")
            g.vars[m.group(1)] = (lo, hi, init)
        elif module and (m := re.fullmatch(r"\[(\w+)\] (.+?) -> (.+);", ln)):
            ups = []
            if m.group(3).strip() != "true":
                for part in _split_top(m.group(3), "+"):
                    bits = _split_top(part, ":")
                    prob, upd = (None, bits[0]) if len(bits) == 1 else (_Expr(bits[0]), bits[1])
                    assigns = []
                    for a in _split_top(upd, "&"):
                        am = re.fullmatch(r"\s*\((\w+)'=(.+)\)\s*", a)
                        if not am:
                            raise SyntaxError(f"bad update {a!r}")
                        assigns.append((am.group(1), _Expr(am.group(2))))
                    ups.append((prob, assigns))
            g.modules[module].append(_Command(m.group(1), _Expr(m.group(2)), ups))
        elif rewards and (m := re.fullmatch(r"\[(\w+)(?:,(\w+))?\] ([^:]+) : (.+);", ln)):
            acts = (m.group(1),) if m.group(2) is None else (m.group(1), m.group(2))
            g.rewards[rewards].append((acts, _Expr(m.group(3)), _Expr(m.group(4))))
        else:
            raise SyntaxError(f"unexpected line {ln!r}")
    if module or rewards:
        raise SyntaxError("unterminated block")
    for player, mod in g.players.items():
        if mod not in g.modules:
            raise SyntaxError(f"player {player} owns unknown module {mod}")
    acts = [{c.action for c in g.modules[m]} for m in g.players.values()]
    if acts[0] & acts[1]:
        raise SyntaxError("players' actions must be distinct")
    for cmds in g.modules.values():
        for c in cmds:
            for _, assigns in c.updates:
                for var, _ in assigns:
                    if var not in g.vars:
                        raise SyntaxError(f"update of {var!r}, which is not a variable")
    return g


def csg_value(g: _Csg, sweeps: int = 2000) -> float:
    """Value of ``<<blue>> R{"cost"}min=? [F "goal"]`` at the initial state, by Shapley VI."""
    names = list(g.vars)
    init = tuple(g.vars[v][2] for v in names)
    env0 = dict(g.consts)
    blue_mod, red_mod = g.players["blue"], g.players["red"]

    def env(s):
        return {**env0, **dict(zip(names, s, strict=True))}

    def avail(mod, s):
        e = env(s)
        cmds = [c for c in g.modules[mod] if c.guard.eval(e)]
        assert len({c.action for c in cmds}) == len(cmds), "two enabled commands, one action"
        return cmds

    def dist(cmd, s):
        e = env(s)
        if not cmd.updates:
            return [(1.0, {})]
        out = [(1.0 if p is None else float(p.eval(e)), {v: x.eval(e) for v, x in asg})
               for p, asg in cmd.updates]
        assert abs(sum(q for q, _ in out) - 1.0) < 1e-12
        return out

    # explore reachable states and build stage games
    states, index, games = [init], {init: 0}, []
    q = 0
    while q < len(states):
        s = states[q]
        q += 1
        if g.labels["goal"].eval(env(s)):
            games.append(None)
            continue
        B, R = avail(blue_mod, s), avail(red_mod, s)
        assert B and R
        cells = {}
        for r, b in itertools.product(R, B):
            # an item on one action counts whenever that action is part of the joint action
            reward = sum(float(val.eval(env(s))) for acts, gd, val in g.rewards["cost"]
                         if set(acts) <= {b.action, r.action} and gd.eval(env(s)))
            succ = []
            for (pb, ub), (pr, ur) in itertools.product(dist(b, s), dist(r, s)):
                nxt = dict(zip(names, s, strict=True))
                nxt.update(ub)
                nxt.update(ur)
                t = tuple(nxt[v] for v in names)
                for v, x in zip(names, t, strict=True):
                    assert g.vars[v][0] <= x <= g.vars[v][1], f"{v}={x} out of range"
                if t not in index:
                    index[t] = len(states)
                    states.append(t)
                succ.append((pb * pr, index[t]))
            cells[(R.index(r), B.index(b))] = (reward, succ)
        games.append((len(R), len(B), cells))
    V = np.zeros(len(states))
    for _ in range(sweeps):
        new = np.zeros_like(V)
        for i, gm in enumerate(games):
            if gm is None:
                continue
            m, n, cells = gm
            Q = np.empty((m, n))
            for (r, b), (rew, succ) in cells.items():
                Q[r, b] = rew + sum(p * V[j] for p, j in succ)
            new[i] = lp_value(Q)
        if np.max(np.abs(new - V)) < 1e-11:
            V = new
            break
        V = new
    return float(V[0])


def _two(**over) -> adgt.Model:
    m = adgt.load_model(TWO)
    return m.with_(**over) if over else m


CASES = {
    "two-branches": {},
    "two-branches-gamma-0.5": {"discount": 0.5},
    "two-branches-2-robots": {"robots": 2},
    "two-branches-ammo-2-gamma-1": {"ammo": 2, "discount": 1},
}


@pytest.mark.parametrize("name", list(CASES))
def test_prism_export_states_the_same_game(name):
    model = _two(**CASES[name])
    text, props = to_prism(model)
    g = parse_csg(text)
    assert set(g.players) == {"blue", "red"}
    assert PRISM_PROPERTY in props
    sol = adgt.solve(model)
    assert csg_value(g) == pytest.approx(sol.value(), rel=TOL, abs=TOL)


@pytest.mark.parametrize("over", [{"ammo": 0}, {"ammo": 0, "discount": 1, "robots": 2}])
def test_prism_export_without_ammo_has_no_single_valued_range(over):
    model = _two(**over)
    text, _ = to_prism(model)
    assert "al : [0..0]" not in text and "const int al = 0;" in text
    ranges = re.findall(r"(\w+) : \[(\d+)\.\.(\d+)\]", text)
    assert ranges and all(int(lo) < int(hi) for _, lo, hi in ranges)
    assert csg_value(parse_csg(text)) == pytest.approx(adgt.solve(model).value(), rel=TOL)


def test_prism_export_one_graph_and_goal_start():
    spec = _two().to_dict()
    spec["graphs"] = ["only"]
    for e in spec["edges"]:
        e["weights"] = e["weights"][:1]
    spec["start"] = {"positions": [1]}
    model = adgt.Model.from_dict(spec)
    text, _ = to_prism(model)
    assert "const int k = 0;" in text and "k : [" not in text
    assert csg_value(parse_csg(text)) == pytest.approx(adgt.solve(model).value(), rel=TOL)
    at_goal = model.with_(positions=[4])
    text, _ = to_prism(at_goal)
    assert "const int p = 0;" in text
    assert csg_value(parse_csg(text)) == 0.0 == adgt.solve(at_goal).value()


@pytest.mark.parametrize("over", [{}, {"robots": 3, "ammo": 2}])
def test_prism_reward_items_linear_in_blue_actions_times_graphs(over):
    model = _two(**over)
    game = adgt.JointStateGraph.from_model(model)
    text, _ = to_prism(model, game=game)
    g = parse_csg(text)
    items = g.rewards["cost"]
    blue_actions = {c.action for c in g.modules["blue"]}
    assert all(len(acts) == 1 and acts[0] in blue_actions for acts, _, _ in items)
    assert len(items) <= len(blue_actions) * model.num_graphs
    assert len({(acts, str(gd.toks)) for acts, gd, _ in items}) == len(items)  # one per pair


def test_prism_export_two_branches_value_is_hand_value():
    g = parse_csg(to_prism(_two(discount=1))[0])
    assert csg_value(g) == pytest.approx(7.5, abs=1e-9)


def test_prism_export_restricted_red_moves_and_distinguishable():
    spec = _two().to_dict()
    spec["graphs"] = ["g1", "g2", "g3"]
    for e in spec["edges"]:
        e["weights"] = [*e["weights"], 5]
    spec["red"] = {"ammo": 1, "moves": {"g1": ["g2"]}}  # g3 unreachable for red from g1
    model = adgt.Model.from_dict(spec).with_(robots=2, positions=[1, 2])
    for reduce in (True, False):
        text, _ = to_prism(model, reduce=reduce)
        # red may not switch g1 -> g3: r2 is only enabled when already on g3
        assert "[r2] k=2 ->" in text
        assert csg_value(parse_csg(text)) == pytest.approx(
            adgt.solve(model, reduce=reduce).value(), rel=TOL)


def test_prism_export_is_strict_and_commented():
    text, props = to_prism(_two())
    assert text.startswith("csg\n")
    assert "const double gamma = 0.999999999;" in text
    assert "//   p=0: [1]  (start)" in text
    assert '<<red>> R{"cost"}max=? [ F "goal" ]' in props
    with pytest.raises(SyntaxError):
        parse_csg(text.replace("endmodule", "", 1))
    with pytest.raises(SyntaxError):
        parse_csg(text.replace("(p'=1)", "(p'=1", 1))


def test_prism_comments_cannot_break_out_of_comment_lines():
    spec = _two().to_dict()
    spec["description"] = "first line\nsecond"
    spec["name"] = "evil\nmodule x"
    text, _ = to_prism(adgt.Model.from_dict(spec))
    parse_csg(text)  # no stray statements


# ---------------------------------------------------------------------- JSON
def test_json_export_full_solution():
    model = _two(robots=2)
    sol = adgt.solve(model)
    d = solution_to_dict(sol)
    json.dumps(d, allow_nan=False)
    assert d["num_states"] == sol.game.num_states == len(d["states"])
    start = [s for s in d["states"] if s["positions"] == d["start"]["positions"]
             and s["graph"] == d["start"]["graph"] and s["ammo"] == d["start"]["ammo"]]
    assert start[0]["value"] == pytest.approx(sol.value())
    for s in d["states"]:
        lo, up = s["value_interval"]
        assert lo <= s["value"] <= up
        pb = [e["probability"] for e in s["blue"]]
        pr = [e["probability"] for e in s["red"]]
        assert min(pb) >= 0 and min(pr) >= 0
        assert sum(pb) == pytest.approx(1.0, abs=1e-9)
        assert sum(pr) == pytest.approx(1.0, abs=1e-9)
        if s["ammo"] == 0:
            assert [e["graph"] for e in s["red"]] == [s["graph"]]
        for e in s["blue"]:
            assert sorted(v for _, v in e["moves"]) == sorted(e["next"])


def test_cli_export_prism_and_json(tmp_path, capsys):
    out = tmp_path / "two.prism"
    assert main(["export", TWO, "--format", "prism", "--out", str(out)]) == 0
    assert (tmp_path / "two.props").read_text().count("<<") == 2
    parse_csg(out.read_text())
    assert main(["export", TWO, "--format", "prism"]) == 0
    stdout = capsys.readouterr().out
    assert "// " + PRISM_PROPERTY in stdout
    parse_csg(stdout)  # properties follow as comments
    js = tmp_path / "two.json"
    assert main(["export", TWO, "--format", "json", "--out", str(js)]) == 0
    d = json.loads(js.read_text())
    assert d["format"] == "adgt-solution" and d["converged"] is True


def test_cli_export_errors(tmp_path, capsys):
    assert main(["export", TWO, "--format", "prism", "--out",
                 str(tmp_path / "missing" / "x.prism")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("adgt: error: --out: cannot write") and "Traceback" not in err
    with pytest.raises(SystemExit) as exc:
        main(["export", TWO, "--format", "dot"])
    assert exc.value.code == 2
