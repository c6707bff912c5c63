#!/usr/bin/env python3
"""The whole-body controller's QP solvers, compared on the QPs of a real walk.

    python diagrams/wbc_solver_benchmark.py [--save FILE.npz | --load FILE.npz]

Records every QP the WBC builds during diagrams/scenarios/walk_forward.yaml (the
controller's ``problem_log``: one WbcProblem per tick, the data both formulations are
built from), then solves each tick's QP with every candidate, in the walk's order (so
warm starts are the ones a walk gives), the candidates interleaved tick by tick in a
rotating order (this machine is noisy: only the ratios within one run mean anything).

Candidates: OSQP on the formulation before (FullWbcQp: accelerations, forces and torques
as variables, the persistent QpWorkspace and settings the WBC had), and on the reduced
formulation (WbcQp: accelerations and forces; the torques recovered); the dense solvers
DAQP (warm-started from the previous active set, and cold), ProxQP (proxsuite), PIQP
and quadprog on the reduced formulation. A solver whose package is not installed is
left out, saying so (the dense ones besides DAQP: ``pip install -e '.[solvers]'``).

Per candidate: build and solve time per tick [ms] (median, p99), failed solves, and of
those the ticks OSQP (before) solved; the largest difference of the joint torques [N m]
and contact forces [N] from OSQP's (before), and from the optimum (the QP before solved
by OSQP to 1e-10, CONVERGED); the largest cost above the best candidate's
on the tick, relative to its magnitude, and the largest constraint violation, both on the
reduced QP (which is the same optimization): how close each is to the optimum.

On the 2-core development machine (3249 ticks, from the hand-over to the end of the walk;
README, "The whole-body controller's QP", has the whole table and its reading):

| solver | build+solve median | build+solve p99 | failed (where OSQP solved) | from the optimum |
| --- | --- | --- | --- | --- |
| OSQP, full QP (before) | 0.546 | 1.029 | 0 (0) | 6.0e-01 |
| OSQP, reduced QP | 0.438 | 1.155 | 0 (0) | 1.1e-02 |
| DAQP, reduced QP, cold start | 0.124 | 0.233 | 0 (0) | 7.7e-05 |
| DAQP, reduced QP, warm start (the WBC's) | 0.091 | 0.190 | 0 (0) | 7.7e-05 |
| ProxQP dense, reduced QP | 0.184 | 0.339 | 0 (0) | 7.0e-04 |
| PIQP dense, reduced QP | 0.322 | 0.610 | 0 (0) | 2.0e-03 |
| quadprog, reduced QP (cold) | 0.209 | 0.494 | 0 (0) | 7.7e-05 |
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

from smartgait.control.qp_workspace import DaqpWorkspace, QpWorkspace
from smartgait.control.wbc import WholeBodyController
from smartgait.control.wbc_qp import FullWbcQp, StanceQp, WbcProblem, WbcQp
from smartgait.robot.description import RobotDescription
from smartgait.runs.assembly import build_run_diagram
from smartgait.runs.execution import run
from smartgait.scenario import Scenario, load_scenario

SCENARIO = Path(__file__).resolve().parent / "scenarios" / "walk_forward.yaml"
BIG = 1e20
"""Stands for an infinite bound where a solver wants finite numbers."""


def record_problems(scenario: Scenario) -> list[WbcProblem]:
    """The WbcProblem of every tick the WBC built a QP in the walk."""
    built = build_run_diagram(scenario, "walking")
    wbc = built.controller.GetSubsystemByName("whole_body_controller")
    wbc.problem_log = []
    run(built, scenario)
    return wbc.problem_log


def save_problems(path: Path, problems: list[WbcProblem]) -> None:
    fields = WbcProblem.FIELDS
    np.savez_compressed(path, **{k: np.stack([getattr(p, k) for p in problems]) for k in fields})


def load_problems(path: Path) -> list[WbcProblem]:
    with np.load(path) as npz:
        data = {name: npz[name] for name in npz.files}  # each read decompresses it
    nv, n_legs = data["mass_matrix"].shape[1], data["stance"].shape[1]
    problems = []
    for t in range(len(data["stance"])):
        p = WbcProblem(nv, n_legs)
        for name in WbcProblem.FIELDS:
            getattr(p, name)[...] = data[name][t]
        problems.append(p)
    return problems


# -- candidates: build(problem) then solve() -> (torques, forces) or None ------------------


class OsqpFull:
    name = "OSQP, full QP (before)"

    def __init__(self, wbc, settings=None):
        self.qp = FullWbcQp(wbc.qp.nv, wbc.qp.n_legs, wbc.qp.weights)
        self.workspace = QpWorkspace(self.qp.p_pattern, self.qp.a_pattern, settings)
        self.warm = None
        self.problem = None

    def build(self, problem):
        self.qp.build(problem)
        self.problem = problem

    def solve(self):
        qp = self.qp
        x = self.workspace.solve(qp.P, qp.q, qp.A, qp.lower, qp.upper, self.warm)
        if x is None:
            return None
        self.warm = x
        return qp.torques(x), qp.forces(x)


def stance_a_pattern(qp: StanceQp) -> np.ndarray:
    """Every nonzero a StanceQp's [I; A] can take."""
    pattern = np.vstack([np.eye(qp.n, dtype=bool), qp.A != 0.0])
    pattern[qp.n : qp.n + qp.n_eq] = True  # stance feet and dynamics (the zeros stay)
    pattern[qp.n + qp.torque_rows.start : qp.n + qp.torque_rows.stop] = True
    return pattern


class Reduced:
    """A candidate on WbcQp: ``solve`` solves the StanceQp of the last build
    (``self.stance``), with a workspace per number of stance legs if the solver keeps one
    (``workspace(stance)`` makes it)."""

    def __init__(self, wbc):
        self.reduced = WbcQp(wbc.qp.nv, wbc.qp.n_legs, wbc.qp.weights)
        self.stance = None
        self.workspaces = {}

    def build(self, problem):
        self.stance = self.reduced.build(problem)

    def solve(self):
        k = self.stance.k
        if k not in self.workspaces:
            self.workspaces[k] = self.workspace(self.stance)
        x = self.solve_with(self.workspaces[k], self.stance)
        if x is None or not np.all(np.isfinite(x)):
            return None
        return self.reduced.torques(x), self.reduced.forces(x)

    def workspace(self, qp):
        return None


class OsqpReduced(Reduced):
    name = "OSQP, reduced QP"

    def workspace(self, qp):
        a = np.vstack([np.eye(qp.n), qp.A])
        return [QpWorkspace(np.ones((qp.n, qp.n), bool), stance_a_pattern(qp)), a, None]

    def solve_with(self, workspace, qp):
        solver, a, warm = workspace
        a[qp.n :] = qp.A
        x = solver.solve(qp.H, qp.g, a, qp.all_lower, qp.all_upper, warm)
        if x is not None:
            workspace[2] = x
        return x


class Daqp(Reduced):
    def __init__(self, wbc, warm_start=False):
        super().__init__(wbc)
        self.warm_start = warm_start
        self.name = "DAQP, reduced QP, " + (
            "warm start (the WBC's)" if warm_start else "cold start"
        )

    def workspace(self, qp):
        return DaqpWorkspace(
            qp.H, qp.g, qp.A, qp.all_lower, qp.all_upper, qp.n_eq, warm_start=self.warm_start
        )

    def solve_with(self, workspace, qp):
        return workspace.solve()


class ProxQp(Reduced):
    name = "ProxQP dense, reduced QP"

    def __init__(self, wbc):
        import proxsuite

        super().__init__(wbc)
        self.proxsuite = proxsuite

    def workspace(self, qp):
        solver = self.proxsuite.proxqp.dense.QP(qp.n, qp.n_eq, qp.n_in, True)
        solver.settings.eps_abs = 1e-6
        solver.settings.initial_guess = (
            self.proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        )
        return [solver, False]

    def solve_with(self, workspace, qp):
        solver, initialized = workspace
        e = qp.n_eq
        data = (
            qp.H,
            qp.g,
            qp.A[:e],
            qp.lower[:e],
            qp.A[e:],
            np.maximum(qp.lower[e:], -BIG),
            np.minimum(qp.upper[e:], BIG),
            np.maximum(qp.x_lower, -BIG),
            np.minimum(qp.x_upper, BIG),
        )
        if initialized:
            solver.update(*data)
        else:
            solver.init(*data)
            workspace[1] = True
        solver.solve()
        if solver.results.info.status != self.proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            return None
        return solver.results.x.copy()


class Piqp(Reduced):
    name = "PIQP dense, reduced QP"

    def __init__(self, wbc):
        import piqp

        super().__init__(wbc)
        self.piqp = piqp

    def workspace(self, qp):
        solver = self.piqp.DenseSolver()
        solver.settings.eps_abs = 1e-6
        solver.settings.eps_rel = 1e-7
        return [solver, False]

    def solve_with(self, workspace, qp):
        solver, initialized = workspace
        e = qp.n_eq
        data = (
            qp.H.T,  # symmetric: its transpose is the Fortran-ordered view PIQP wants
            qp.g,
            np.asfortranarray(qp.A[:e]),
            qp.lower[:e],
            np.asfortranarray(qp.A[e:]),
            qp.lower[e:],
            qp.upper[e:],
            qp.x_lower,
            qp.x_upper,
        )
        if initialized:
            solver.update(*data)
        else:
            solver.setup(*data)
            workspace[1] = True
        if solver.solve() != self.piqp.PIQP_SOLVED:
            return None
        return solver.result.x.copy()


class Quadprog(Reduced):
    name = "quadprog, reduced QP (cold)"

    def __init__(self, wbc):
        import quadprog

        super().__init__(wbc)
        self.quadprog = quadprog

    def solve_with(self, workspace, qp):
        e = qp.n_eq
        # C' x >= b: the equalities, then each finite side of a row or a variable bound.
        rows = np.vstack([np.eye(qp.n), qp.A])
        lower_finite = np.isfinite(qp.all_lower)
        upper_finite = np.isfinite(qp.all_upper)
        lower_finite[qp.n : qp.n + e] = upper_finite[qp.n : qp.n + e] = False
        C = np.vstack([qp.A[:e], rows[lower_finite], -rows[upper_finite]])
        b = np.concatenate([qp.lower[:e], qp.all_lower[lower_finite], -qp.all_upper[upper_finite]])
        try:
            return self.quadprog.solve_qp(qp.H, -qp.g, C.T, b, e)[0]
        except ValueError:  # quadprog's word for infeasible or singular
            return None


CONVERGED = {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 200000}
"""OSQP on the full QP run to these tolerances (and polished) stands for the exact
optimum of the formulation before."""

OPTIONAL = {ProxQp: "proxsuite", Piqp: "piqp", Quadprog: "quadprog"}


def quality(qp: StanceQp, x: np.ndarray) -> tuple[float, float]:
    """Cost and largest constraint violation of x on a StanceQp."""
    cost = 0.5 * x @ qp.H @ x + qp.g @ x
    rows = np.concatenate([x, qp.A @ x])
    violation = np.max(np.maximum(qp.all_lower - rows, rows - qp.all_upper))
    return float(cost), max(float(violation), 0.0)


def judge(reduced: WbcQp, problem: WbcProblem, torques, forces) -> tuple[float, float]:
    """Cost and violation of a solution given as torques and forces (3 per leg), on the
    reduced QP (after reduced.build(problem)): vdot from the dynamics; a force on a
    swinging foot counts as a violation."""
    rhs = np.concatenate([np.zeros(6), torques]) + problem.foot_jacobian.T @ forces - problem.bias
    vdot = np.linalg.solve(problem.mass_matrix, rhs)
    stance = np.repeat(problem.stance, 3)
    cost, violation = quality(reduced.current, np.concatenate([vdot, forces[stance]]))
    return cost, max(violation, float(np.max(np.abs(forces[~stance]), initial=0.0)))


def benchmark(problems: list[WbcProblem], wbc) -> list[dict]:
    candidates = [OsqpFull(wbc), OsqpReduced(wbc), Daqp(wbc), Daqp(wbc, warm_start=True)]
    for cls, package in OPTIONAL.items():
        if importlib.util.find_spec(package) is None:
            print(f"({cls.name} left out: {package} is not installed)")
        else:
            candidates.append(cls(wbc))
    k = len(candidates)
    build = np.zeros((len(problems), k))
    solve = np.zeros((len(problems), k))
    solutions = [[None] * k for _ in problems]
    for t, problem in enumerate(problems):
        for j in np.roll(np.arange(k), t):
            c = candidates[j]
            start = time.perf_counter()
            c.build(problem)
            built = time.perf_counter()
            solutions[t][j] = c.solve()
            solve[t, j] = time.perf_counter() - built
            build[t, j] = built - start
    # The formulation before, converged, outside the timing.
    converged = OsqpFull(wbc, CONVERGED)
    optimum = []
    for problem in problems:
        converged.build(problem)
        optimum.append(converged.solve())
    # Quality, outside the timing: every solution on the same reduced QP.
    reduced = WbcQp(wbc.qp.nv, wbc.qp.n_legs, wbc.qp.weights)
    costs = np.full((len(problems), k), np.nan)
    violations = np.full((len(problems), k), np.nan)
    for t, problem in enumerate(problems):
        reduced.build(problem)
        for j, solution in enumerate(solutions[t]):
            if solution is not None:
                costs[t, j], violations[t, j] = judge(reduced, problem, *solution)
    best = np.nanmin(costs, axis=1)
    rows = []
    reference_ok = np.array([s[0] is not None for s in solutions])
    for j, c in enumerate(candidates):
        ok = np.array([s[j] is not None for s in solutions])
        both = ok & reference_ok
        d_tau = max(
            (np.abs(s[j][0] - s[0][0]).max() for s, b in zip(solutions, both, strict=True) if b),
            default=np.nan,
        )
        d_f = max(
            (np.abs(s[j][1] - s[0][1]).max() for s, b in zip(solutions, both, strict=True) if b),
            default=np.nan,
        )
        d_opt = max(
            (
                max(np.abs(s[j][0] - o[0]).max(), np.abs(s[j][1] - o[1]).max())
                for s, o in zip(solutions, optimum, strict=True)
                if s[j] is not None and o is not None
            ),
            default=np.nan,
        )
        total = (build[:, j] + solve[:, j]) * 1e3
        gap = (costs[ok, j] - best[ok]) / np.maximum(np.abs(best[ok]), 1.0)
        rows.append(
            {
                "solver": c.name,
                "build_ms": np.median(build[:, j]) * 1e3,
                "solve_median_ms": np.median(solve[:, j]) * 1e3,
                "solve_p99_ms": np.percentile(solve[:, j], 99) * 1e3,
                "total_median_ms": np.median(total),
                "total_p99_ms": np.percentile(total, 99),
                "failed": int(np.sum(~ok)),
                "failed_where_osqp_solved": int(np.sum(~ok & reference_ok)),
                "max_dtau": d_tau,
                "max_df": d_f,
                "max_from_optimum": d_opt,
                "max_cost_gap": float(np.max(gap)) if gap.size else np.nan,
                "max_violation": float(np.nanmax(violations[:, j])) if ok.any() else np.nan,
            }
        )
    return rows


def print_table(rows: list[dict], ticks: int) -> None:
    print(
        f"\n{ticks} ticks of walk_forward.yaml; times per tick [ms]; dtau, df: largest "
        "difference from OSQP (before); from the optimum: largest torque or force difference "
        "from the formulation before solved to 1e-10; cost gap relative to the best "
        "candidate's on the tick\n"
    )
    print(
        "| solver | build | solve median | solve p99 | build+solve median | build+solve p99 "
        "| failed (where OSQP solved) | max dtau [N m] | max df [N] | from the optimum "
        "| max cost gap | max violation |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(
            f"| {r['solver']} | {r['build_ms']:.3f} | {r['solve_median_ms']:.3f} "
            f"| {r['solve_p99_ms']:.3f} | {r['total_median_ms']:.3f} | {r['total_p99_ms']:.3f} "
            f"| {r['failed']} ({r['failed_where_osqp_solved']}) | {r['max_dtau']:.1e} "
            f"| {r['max_df']:.1e} | {r['max_from_optimum']:.1e} | {r['max_cost_gap']:.1e} "
            f"| {r['max_violation']:.1e} |"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--save", type=Path, metavar="FILE.npz", help="keep the recorded QPs")
    parser.add_argument("--load", type=Path, metavar="FILE.npz", help="QPs recorded before")
    parser.add_argument("--scenario-text", default="", help="YAML laid over walk_forward.yaml")
    args = parser.parse_args(argv)

    scenario = load_scenario(filename=SCENARIO, text=args.scenario_text)
    wbc = WholeBodyController(
        RobotDescription.load(scenario.robot), scenario.controller, scenario.terrain.friction
    )
    if args.load:
        problems = load_problems(args.load)
    else:
        problems = record_problems(scenario)
        if args.save:
            save_problems(args.save, problems)
            print(f"wrote {args.save}")
    if not problems:
        print("the WBC built no QP in the walk", file=sys.stderr)
        return 1
    print_table(benchmark(problems, wbc), len(problems))
    return 0


if __name__ == "__main__":
    sys.exit(main())
