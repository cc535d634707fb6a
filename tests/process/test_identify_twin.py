"""`identify twin` through the real CLI: a logged run of a "robot" whose twin is perturbed away from the
defaults (the in-process twin stands in for it: short runs), fitted back from the defaults."""

from __future__ import annotations

import json
import math
import shutil
import tomllib
from pathlib import Path

import pytest

from salamander_rt.config.calibration import load_calibration
from tests.support.emulator_process import run_cli

CALIBRATION_DIR = Path(__file__).resolve().parents[2] / "calibration"
TRUTH = {"XL-320.stall": 0.6, "foot_friction": 0.63, "latency_s": 0.02}


def perturbed(tmp: Path) -> Path:
    target = tmp / "robot-calibration"
    shutil.copytree(CALIBRATION_DIR, target)
    twin = target / "twin.toml"
    text = twin.read_text().replace("foot_friction = 0.9 ", "foot_friction = 0.63 ")
    text = text.replace("[physics]\n", "[physics]\ncommand_latency_s = 0.02\n")
    twin.write_text(text + '\n[servos."XL-320".scale]\nstall_torque_nm = 0.6\n')
    return target


@pytest.fixture(scope="module")
def fitted(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, object]]:
    tmp = tmp_path_factory.mktemp("identify-twin")
    done = run_cli(
        "run", "--backend", "sim", "--spine", "sine", "--duration", "8", "--config", str(perturbed(tmp)),
        "--log", str(tmp / "logs"),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    [log] = (tmp / "logs").glob("*.mcap")
    out = tmp / "fitted" / "twin.toml"
    done = run_cli(
        "identify", "twin", str(log), "--params", ",".join(TRUTH), "--out", str(out), "--json", str(tmp / "fit.json"),
        "--save", str(tmp / "fit.rrd"), "--iterations", "30", "--workers", "2", "--search", "local",
        timeout_s=600.0,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "not separable" not in done.stdout or "latency_s" not in done.stdout
    return out, json.loads((tmp / "fit.json").read_text())


def test_out_may_name_the_folder_of_the_twin_file(tmp_path: Path) -> None:
    from salamander_rt.cli.identify_twin import twin_out

    assert twin_out(tmp_path) == tmp_path / "twin.toml"
    assert twin_out(tmp_path / "fitted" / "twin.toml") == tmp_path / "fitted" / "twin.toml"
    assert twin_out(tmp_path / "not-yet") == tmp_path / "not-yet" / "twin.toml"  # not a file named not-yet


@pytest.mark.slow
def test_the_fit_shrinks_the_gaps_by_four_fifths(fitted: tuple[Path, dict[str, object]]) -> None:
    _, report = fitted
    [run] = report["runs"]  # type: ignore[index]
    before, after = run["before"], run["after"]
    assert after["angle_rms_mean_rad"] <= 0.2 * before["angle_rms_mean_rad"]
    # 8 s is too short for the displacements to part much (a few mm): within 5 mm, or four fifths less
    assert after["displacement_error_m"] <= max(0.2 * before["displacement_error_m"], 0.005)


@pytest.mark.slow
def test_the_perturbed_parameters_are_recovered_within_15_percent(fitted: tuple[Path, dict[str, object]]) -> None:
    _, report = fitted
    parameters = report["parameters"]  # type: ignore[index]
    for name, truth in TRUTH.items():
        assert parameters[name]["value"] == pytest.approx(truth, rel=0.15), name
        assert parameters[name]["std"] > 0.0


@pytest.mark.slow
def test_the_fitted_twin_is_a_calibration_folder_with_its_uncertainty(fitted: tuple[Path, dict[str, object]]) -> None:
    out, report = fitted
    calibration = load_calibration(out.parent)  # robot.toml and the servo files beside it
    twin = calibration.twin
    values = report["parameters"]  # type: ignore[index]
    assert twin.foot_friction == pytest.approx(values["foot_friction"]["value"], rel=1e-4)
    assert twin.command_latency_s == pytest.approx(values["latency_s"]["value"], rel=1e-4)
    assert twin.servos["XL-320"].scale["stall_torque_nm"] == pytest.approx(values["XL-320.stall"]["value"], rel=1e-4)
    assert set(twin.fit_std) == set(TRUTH)
    text = out.read_text()
    assert "# rubber-tipped feet" in text  # the base file's comments kept
    assert "identify twin" in tomllib.loads(text)["fit"]["command"]
    assert (out.parent / "fit.rrd").exists() is False and (out.parent.parent / "fit.rrd").stat().st_size > 100_000


def robot_with_foot_friction(tmp: Path, friction: float) -> Path:
    target = tmp / f"robot-{friction:g}"
    shutil.copytree(CALIBRATION_DIR, target)
    twin = target / "twin.toml"
    twin.write_text(twin.read_text().replace("foot_friction = 0.9 ", f"foot_friction = {friction:g} "))
    return target


@pytest.mark.slow
def test_the_jackknife_sees_runs_that_disagree(tmp_path: Path) -> None:
    """Two runs of two robots that differ in foot friction: each fits well, the pair does not. The
    Jacobian's std sees only the residual at the compromise; the jackknife (the fit without each run)
    sees the runs disagree, and the fit says the friction is not determined by them."""
    logs = []
    for friction in (0.45, 1.2):
        robot = robot_with_foot_friction(tmp_path, friction)
        done = run_cli(
            "run", "--backend", "sim", "--spine", "sine", "--duration", "4", "--config", str(robot),
            "--log", str(tmp_path / f"logs-{friction:g}"),
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
        logs += [str(p) for p in (tmp_path / f"logs-{friction:g}").glob("*.mcap")]
    done = run_cli(
        "identify", "twin", *logs, "--params", "foot_friction", "--out", str(tmp_path / "fitted"),
        "--json", str(tmp_path / "fit.json"), "--iterations", "15", "--workers", "2", "--search", "local",
        timeout_s=600.0,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / "fit.json").read_text())
    fitted = report["parameters"]["foot_friction"]
    alone = sorted(v["foot_friction"] for v in report["without"].values())  # each run's own fit
    assert alone[0] == pytest.approx(0.45, rel=0.1) and alone[1] == pytest.approx(1.2, rel=0.1)
    spread = math.sqrt(sum((a - fitted["value"]) ** 2 for a in alone) / 2)  # √((G − 1)/G Σ (θ_g − θ̂)²)
    assert fitted["std_jackknife"] == pytest.approx(spread, rel=1e-6)
    assert fitted["std_jackknife"] > 10 * fitted["std_jacobian"]
    assert fitted["std"] == max(fitted["std_jackknife"], fitted["std_jacobian"])
    assert not fitted["determined"]
    assert "not determined by these runs" in done.stdout and "foot_friction" in done.stdout
