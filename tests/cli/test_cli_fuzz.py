"""CLI robustness: bad arguments, paths and option values exit 2 with one clear message, never a traceback.

Most cases run in ONE interpreter that calls the real entry point
``pctl_varpomdp.cli.main`` per argument list (``run_cli.each``: starting a
Python per case would cost seconds); a few run as separate processes.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

SPECS = Path(__file__).resolve().parents[2] / "specs"
MDP = SPECS / "operators" / "mdp.json"
PROPS = 'Pmax=? [ F<=3 "goal" ]'

@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    (d / "empty.json").write_text("")
    (d / "empty.pctl").write_text("")
    (d / "comments.pctl").write_text("// nothing here\n/* at all */\n")
    (d / "garbage.json").write_bytes(bytes(range(256)) * 3)
    (d / "garbage.pctl").write_bytes(b"\xff\xfe\x00P>=1" + bytes(range(128, 256)))
    (d / "model.txt").write_text(MDP.read_text())
    (d / "dir.json").mkdir()
    (d / "dir.pctl").mkdir()
    (d / "deep.json").write_text("[" * 100000 + "]" * 100000)
    (d / "notobj.json").write_text("[1, 2, 3]")
    (d / "bigint.json").write_text(MDP.read_text().replace("0.5", "1" + "0" * 400, 1))
    (d / "afile").write_text("x")
    (d / "threshold.pctl").write_text('P>=1 [ F "goal" ];\nP>=2 [ F "goal" ];\n')
    return d


def _cases(d):
    m, f = str(MDP), str(d)
    blocked = str(d / "afile" / "out")  # a path under a regular file can never be created, even by root
    return [
        # (argv, words the message must contain)
        ([], "required"),
        (["nonsense"], "invalid choice"),
        (["parse"], "required"),
        (["info"], "required"),
        (["check", m], "required"),
        (["parse", f + "/empty.pctl"], "no properties"),
        (["parse", f + "/comments.pctl"], "no properties"),
        (["parse", f + "/garbage.pctl"], "UTF-8"),
        (["parse", f + "/dir.pctl"], "directory"),
        (["parse", f + "/missing.pctl"], "not found"),
        (["parse", 'P>=1 [ F<=k "a" ]', "--const", "k"], "NAME=VALUE"),
        (["parse", 'P>=1 [ F<=k "a" ]', "--const", "k=abc"], "k=abc"),
        (["parse", 'P>=1 [ F<=k "a" ]', "--const", "k=1.5"], "not an integer"),
        (["parse", 'P>=1 [ F<=k "a" ]', "--const", "k=1e999"], "not finite"),
        (["parse", 'P>=1 [ F<=k "a" ]', "--const", "k=3,k=4"], "twice"),
        (["parse", 'P>=1 [ F "a" ]', "--const", "zz=3"], "zz"),
        (["info", f + "/empty.json"], "not valid JSON"),
        (["info", f + "/garbage.json"], "UTF-8"),
        (["info", f + "/dir.json"], "directory"),
        (["info", f + "/missing.json"], "not found"),
        (["info", f + "/model.txt"], "unsupported model file type"),
        (["info", f + "/deep.json"], "too deep"),
        (["info", f + "/notobj.json"], "object"),
        (["info", f + "/bigint.json"], "transitions.safe[0][0]"),
        (["info", m, "--dot", blocked], "--dot"),
        (["info", m, "--dot", f], "--dot"),
        (["check", f + "/garbage.json", PROPS], "UTF-8"),
        (["check", f + "/dir.json", PROPS], "directory"),
        (["check", str(SPECS / "operators" / "mdp.pctl"), m], "unsupported model file type"),
        (["check", m, f + "/empty.pctl"], "no properties"),
        (["check", m, f + "/comments.pctl"], "no properties"),
        (["check", m, f + "/garbage.pctl"], "UTF-8"),
        (["check", m, f + "/dir.pctl"], "directory"),
        (["check", m, f + "/missing.pctl"], "not found"),
        (["check", m, f + "/threshold.pctl"], "line 2, column 4"),
        (["check", m, f + "/threshold.pctl"], "threshold.pctl)"),  # the file is named under the caret
        (["parse", f + "/threshold.pctl"], "threshold.pctl)"),
        (["check", m, PROPS, "--confidence", "0"], "--confidence"),
        (["check", m, PROPS, "--confidence", "1"], "--confidence"),
        (["check", m, PROPS, "--confidence", "1.5"], "--confidence"),
        (["check", m, PROPS, "--confidence", "-0.1"], "--confidence"),
        (["check", m, PROPS, "--confidence", "nan"], "--confidence"),
        (["check", m, PROPS, "--confidence", "abc"], "--confidence"),
        (["check", m, PROPS, "--episodes", "0"], "--episodes"),
        (["check", m, PROPS, "--episodes", "-3"], "--episodes"),
        (["check", m, PROPS, "--belief-points", "0"], "--belief-points"),
        (["check", m, PROPS, "--samples", "-1"], "--samples"),
        (["check", m, PROPS, "--seed", "-1"], "--seed"),
        (["check", m, PROPS, "--seed", "x"], "--seed"),
        (["check", m, PROPS, "--mode", "bogus"], "--mode"),
        (["check", m, PROPS, "--const", "H"], "NAME=VALUE"),
        (["check", m, PROPS, "--const", "=3"], "--const"),
        (["check", m, PROPS, "--const", "zz=3"], "zz"),
        (["check", m, 'Pmax=? [ F<=k "goal" ]', "--const", "k=-1"], "negative"),
        (["check", m, 'Pmax=? [ F<=k "goal" ]', "--const", "k=2,k=3"], "twice"),
        (["check", m, 'Pmax=? [ F<=k "goal" ]', "--const", "k=1e999"], "not finite"),
        (["check", m, PROPS, "--plot", blocked + ".png"], "--plot"),
        (["check", m, PROPS, "--plot", f], "--plot"),
        (["check", m, PROPS, "--policy", blocked + ".json"], "--policy"),
        (["check", m, PROPS, "--policy", f], "--policy"),
    ]


def test_bad_arguments_exit_2_with_one_message(run_cli, files):
    cases = _cases(files)
    results = run_cli.each([c[0] for c in cases])
    failures = []
    for (argv, words), (code, err) in zip(cases, results):
        if code != 2 or "Traceback" in err or words not in err or "error" not in err:
            failures.append(f"{argv}: exit {code}, stderr {err[-300:]!r}")
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("argv, words", [
    (["check", "{m}", "{d}/garbage.pctl"], "UTF-8"),
    (["info", "{d}/deep.json"], "too deep"),
    (["check", "{m}", "P>=1 [ F \"goal\" ]", "--seed", "-5"], "--seed"),
])
def test_real_processes_exit_2_without_traceback(run_cli, files, argv, words):
    proc = run_cli(*[a.format(m=MDP, d=files) for a in argv])
    assert proc.returncode == 2
    assert words in proc.stderr
    assert len([line for line in proc.stderr.splitlines() if "error:" in line]) == 1


def test_huge_seed_is_accepted(run_cli):
    proc = run_cli("check", MDP, PROPS, "--seed", 10 ** 30, "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["properties"][0]["estimate"] is not None
