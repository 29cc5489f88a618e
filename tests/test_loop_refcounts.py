"""The compiled control period counts no references.

Compiled code increfs and decrefs (atomically) every array it binds that numba's pruning pass
does not prove unneeded; in the period these cost more than the printed plant's arithmetic (28
such calls a period took a third of its time before they were removed). This compiles the loop
body afresh in a subprocess (an uncached compile is the only one numba lets us inspect), takes
its optimized LLVM IR, and counts the ``NRT_incref``/``NRT_decref`` calls in the blocks that lie
on a cycle of the body's control-flow graph: the period loop and every loop inside it. The
calls outside cycles (binding the structures once per chunk, the exits) are free.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import flexjoint

SRC = Path(flexjoint.__file__).resolve().parent

_PROGRAM = """
import sys
import flexjoint
from flexjoint import controllers, scenarios
from flexjoint.simulate import loop, simulate
robot, body = flexjoint.load(sys.argv[1]), sys.argv[2]
sc = scenarios.paper_scenario(robot, duration=0.01)
law = controllers.CSMC.from_bandwidth(robot.n, compensation="model" if body == "full" else None)
simulate(robot, law, sc, progress=False, compute_xi=False)
fn = loop._run_periods if body == "full" else loop._run_periods_plain
sys.stdout.write(next(iter(fn.inspect_llvm().values())))
"""


def loop_refcounts(ir: str) -> tuple[int, dict[str, int]]:
    """``(blocks on a cycle, {block: reference-count calls})`` of the first function in ``ir``."""
    body = ir[ir.index("\ndefine "):]
    body = body[: body.index("\n}\n")]
    blocks: dict[str, list[str]] = {"%entry": []}
    order, cur = ["%entry"], "%entry"
    for line in body.splitlines()[1:]:
        m = re.match(r"^([-\w.$]+):", line)
        if m:
            cur = "%" + m.group(1)
            blocks[cur] = []
            order.append(cur)
        else:
            blocks[cur].append(line)
    # successors: the labels a block's terminator names (phi nodes name blocks without "label")
    succ = {b: sorted(set(re.findall(r"label (%[-\w.$]+)", "\n".join(lines))) & blocks.keys())
            for b, lines in blocks.items()}
    # Tarjan's strongly connected components, without recursion (the body has ~600 blocks)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    size: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    for root in order:
        if root in index:
            continue
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        work = [(root, iter(succ[root]))]
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(succ[w])))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    members = []
                    while not members or members[-1] != v:
                        members.append(stack.pop())
                        on_stack.discard(members[-1])
                    for w in members:
                        size[w] = len(members)
    cyclic = [b for b in blocks if size[b] > 1 or b in succ[b]]
    calls = {b: sum(1 for line in blocks[b] if re.search(r"call void @NRT_(incref|decref)\(", line))
             for b in cyclic}
    return len(cyclic), {b: n for b, n in calls.items() if n}


def test_the_cycle_finder_sees_a_loop_and_its_calls():
    """The IR reader on a hand-written function: a loop (two blocks) with one incref, an exit
    with a decref that is on no cycle."""
    ir = """
define i32 @f(ptr %a) {
entry:
  br label %head
head:
  %i = phi i64 [ 0, %entry ], [ %j, %body ]
  %c = icmp slt i64 %i, 10
  br i1 %c, label %body, label %exit
body:
  tail call void @NRT_incref(ptr %a)
  %j = add i64 %i, 1
  br label %head
exit:
  tail call void @NRT_decref(ptr %a)
  ret i32 0
}
"""
    assert loop_refcounts(ir) == (2, {"%body": 1})


@pytest.mark.slow
@pytest.mark.parametrize("robot, body", [("paper-printed", "plain"), ("two-link", "plain"),
                                         ("paper-printed", "full")])
def test_the_control_period_counts_no_references(tmp_path, robot, body):
    """No reference-count call in the period loop, compiled afresh (a copy of the package, an
    empty numba cache): the plain body most runs take (the printed plant's closed-form branch
    and the two-link's chain passes, from its URDF: one compiled body, run both anyway) and the
    full body of model compensation and long chains (its calls take the loop's own arrays)."""
    pkg = tmp_path / "src" / "flexjoint"
    shutil.copytree(SRC, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    env = dict(os.environ, PYTHONPATH=str(pkg.parent), NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               FLEXJOINT_NO_WARMUP="1")
    out = subprocess.run([sys.executable, "-c", _PROGRAM, robot, body], env=env, capture_output=True,
                         text=True, timeout=900, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    cyclic, calls = loop_refcounts(out.stdout)
    assert cyclic > 100  # the period loop was found (about 620 of its 640 blocks)
    assert calls == {}, f"reference counting in the period: {calls}"
