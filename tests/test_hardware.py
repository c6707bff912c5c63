"""The hardware path end to end: the controller on the hardware station in this process,
smartgait-bridge (the simulated robot behind the link) in a second one, over loopback.

Everything runs on a robot clock at LINK_TEST_RATE (hardware.real_time_rate; every limit
is in robot-clock seconds). diagrams/link_benchmark.py walks at 1x, as on the robot.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zmq

from smartgait.control.supervisor import HOLD_BEFORE_WALKING
from smartgait.hardware.link import LinkFault
from smartgait.hardware.protocol import VelocityCommand, encode_velocity_command
from smartgait.hardware.security import generate_keys
from smartgait.messages import POSITION, STATION_STATUS_FIELDS
from smartgait.metrics import write_metrics
from smartgait.runs import run_stand_on_hardware, run_walk_on_hardware
from smartgait.scenario import load_scenario
from smartgait.station import MakeStation, StationPorts
from smartgait.testing.bridge_process import bridge_command
from smartgait.testing.endpoints import loopback_hardware_text

ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "diagrams" / "scenarios" / "hardware_walk.yaml"
WALK_WINDOW_START = 2.3  # robot time: stance held 0.6 s, walk from 1.3 s, ramp and a period

LINK_TEST_RATE = 0.25
"""The tests' robot clock, a quarter of the wall clock. At 1x the controller needs
0.4-0.85 of a core and the simulated robot 0.35-0.7 on this 2-core machine as its speed
changes over an hour (diagrams/link_benchmark.py): on a slow stretch the two together do
not keep 1x and the walk faults (CLOCK_LAG) in most runs, beside a CPU-bound process in
every run. At 0.4x a CPU-bound process beside the tests still broke two of them (a
slowdown of the whole machine for half a second put the controller 0.18 s behind), at
0.25x none. On the robot the simulated robot's core is free for the controller."""


def link_text(extra: str = "") -> str:
    """The hardware overlay every test here runs with: loopback endpoints, the robot's
    clock at LINK_TEST_RATE, and ``extra`` fields."""
    return loopback_hardware_text(
        f"real_time_rate: {LINK_TEST_RATE}" + (f", {extra}" if extra else "")
    )


class Bridge:
    """smartgait-bridge in a subprocess; ``metrics`` after it ends."""

    def __init__(self, tmp_path: Path, scenario_file: Path | None, text: str, *args: str):
        self.out = tmp_path / "bridge.json"
        self.command = bridge_command(self.out, text, scenario_file, *args)

    def __enter__(self) -> Bridge:
        self.process = subprocess.Popen(self.command, cwd=ROOT)
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.process.wait(timeout=120)
        finally:
            if self.process.poll() is None:
                self.process.kill()

    def metrics(self) -> dict:
        assert self.process.wait(timeout=120) == 0
        return json.loads(self.out.read_text())


def test_sim_and_hardware_stations_have_the_same_ports():
    scenario = load_scenario(text=link_text())
    ports = StationPorts("littlestrong")

    def names(station):
        inputs = {station.get_input_port(i).get_name() for i in range(station.num_input_ports())}
        outputs = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
        return inputs | outputs

    sim = names(MakeStation(scenario))
    with MakeStation(scenario, hardware=True) as hardware_station:
        hardware = names(hardware_station)
    assert sim - ports.sim_only_ports() == hardware == ports.robot_ports()


def test_no_robot_is_a_clear_error():
    scenario = load_scenario(text=link_text("connect_timeout: 0.3") + "\nduration: 0.1")
    with pytest.raises(ConnectionError, match=r"no robot state at tcp://127\.0\.0\.1:\d+ within"):
        run_stand_on_hardware(scenario)


def walk_through_the_bridge(tmp_path, keys: bool = False):
    """0.3 m/s for 4 s through two processes; (controller metrics, bridge metrics).
    ``keys``: over CurveZMQ, with certificates made by smartgait-keys."""
    extra = ""
    if keys:
        generate_keys(tmp_path / "keys")
        extra = (
            f"keys: {{robot: '{tmp_path / 'keys' / 'robot.key_secret'}', "
            f"controller: '{tmp_path / 'keys' / 'controller.key_secret'}'}}"
        )
    text = link_text(extra)
    scenario = load_scenario(WALK, text=text)
    with Bridge(tmp_path, WALK, text, "--window-start", str(WALK_WINDOW_START)) as bridge:
        controller = run_walk_on_hardware(scenario).metrics
    robot = bridge.metrics()
    write_metrics(controller, tmp_path / "controller.json")  # what walk.py --metrics writes
    print(json.dumps({k: controller[k] for k in ("safety", "station", "wbc")}))
    return controller, robot


def assert_walked_cleanly(controller, robot):
    """Tracked within 15% (the in-process test's tolerance), with no fault: the fault
    log names the limit that tripped, if one did."""
    assert not robot["fell"]
    vx, vy, _ = robot["mean_velocity_mps"]
    assert vx == pytest.approx(0.3, rel=0.15) and abs(vy) < 0.05
    assert controller["station"]["fault_onsets"] == 0, controller["station"]["fault_log"]
    assert controller["station"]["fault_log"] == []
    assert controller["safety"]["events"] == 0
    assert controller["wbc"]["failed_solves"] == 0
    # Damping before the controller's first torque command (the link damps the robot
    # until it runs), and after it at most one: the link's last, when it shuts down.
    link = robot["link"]
    assert link["commands_by_mode"]["damping"] - link["damping_before_control"] <= 1


def test_walks_through_the_hardware_station_and_the_bridge_with_keys(tmp_path, capfd):
    """Over CurveZMQ, as on a robot across a network (the other tests here run in the
    clear on loopback)."""
    controller, robot = walk_through_the_bridge(tmp_path, keys=True)
    assert_walked_cleanly(controller, robot)
    assert "running without CurveZMQ keys" not in capfd.readouterr().err
    # The CPU budget link_benchmark.py reports: each of the controller's threads has its
    # CPU per tick measured, the watchdog's far below the diagram's, and one thread's no
    # more than the wall time of a tick on the robot's clock.
    scenario = load_scenario(WALK, text=link_text())
    wall_per_tick_ms = 1e3 / scenario.controller.rate / scenario.hardware.real_time_rate
    cpu = controller["station"]["cpu_ms_per_tick"]
    assert 0 < cpu["link_thread"] < cpu["diagram_thread"] <= wall_per_tick_ms, cpu
    assert robot["cpu_per_robot_second"] > 0


def test_walks_through_the_bridge_beside_a_busy_process(tmp_path):
    """The controller computer of a robot runs other programs too: the same walk, the
    same checks, with a CPU-bound process beside the two."""
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        controller, robot = walk_through_the_bridge(tmp_path)
    finally:
        busy.kill()
        busy.wait()
    assert_walked_cleanly(controller, robot)


def test_walks_with_five_percent_of_states_dropped(tmp_path):
    text = link_text()
    scenario = load_scenario(WALK, text=text)
    args = ("--window-start", str(WALK_WINDOW_START), "--drop", "0.05", "--seed", "3")
    with Bridge(tmp_path, WALK, text, *args) as bridge:
        run = run_walk_on_hardware(scenario)
        controller = run.metrics
    robot = bridge.metrics()
    print(json.dumps({k: controller[k] for k in ("safety", "station", "wbc")}))
    dropped = robot["link"]["states_dropped"]
    assert dropped > 0.03 * (robot["link"]["states_sent"] + dropped)
    # Seen as sequence gaps, except drops before the controller's first state or after
    # its last.
    assert controller["station"]["states_missed"] == pytest.approx(dropped, abs=10)
    assert not robot["fell"]
    assert robot["mean_velocity_mps"][0] == pytest.approx(0.3, rel=0.15)


def stand_on_hardware(tmp_path, *bridge_args):
    """2 s (robot clock) of the stand-up controller on the hardware station, against a
    standing robot in the bridge; (controller-side logs, the bridge's metrics)."""
    text = "initial_pose: {kind: standing}\nduration: 2.0\n" + link_text()
    with Bridge(tmp_path, None, text, *bridge_args) as bridge:
        logs = run_stand_on_hardware(load_scenario(text=text))
    return logs, bridge.metrics()


def test_frozen_state_stream_gets_damping_within_50_ms_and_control_resumes(tmp_path):
    """The bridge stops its state stream for 0.1 s."""
    logs, robot = stand_on_hardware(tmp_path, "--freeze-at", "1.0", "--freeze-duration", "0.1")
    link = robot["link"]
    print(
        f"damping after freeze {link['damping_after_freeze_robot_ms']:.1f} ms robot clock "
        f"({link['damping_after_freeze_wall_ms']:.1f} ms wall)"
    )
    assert link["damping_after_freeze_robot_ms"] < 50.0
    assert link["commands_by_mode"]["damping"] - link["damping_before_control"] >= 1
    times, fault = logs["station_fault"]
    assert np.any(fault[:, 0] == LinkFault.STALE_STATE)
    assert fault[-1, 0] == LinkFault.OK  # healthy again: torque commands resumed
    # The stand-up's commands again after the freeze (PD commands: its joint PD runs on
    # the drives): before it (1.0 s) there were 500 of them.
    assert link["commands_by_mode"]["pd"] > 0.85 * 2.0 * 500


def test_malformed_and_nan_states_are_rejected_counted_and_never_applied(tmp_path):
    logs, robot = stand_on_hardware(tmp_path, "--garbage-at", "0.8,1.0", "--nan-at", "1.2,1.4,1.6")
    assert robot["link"]["garbage_sent"] == 2 and robot["link"]["nan_sent"] == 3
    status = logs["station_status"][1][-1]
    assert status[STATION_STATUS_FIELDS.index("states_malformed")] == 5
    assert np.all(np.isfinite(logs["joint_position_measured"][1]))
    assert np.any(logs["station_fault"][1][:, 0] == LinkFault.MALFORMED_STATE)
    assert logs["station_fault"][1][-1, 0] == LinkFault.OK
    assert not robot["fell"]


def publish_velocity(endpoint: str, velocity, until: float, stop: threading.Event) -> None:
    """A teleop: sends ``velocity`` at 20 Hz until the wall time ``until``."""
    context = zmq.Context()
    sock = context.socket(zmq.PUB)
    sock.connect(endpoint)
    seq = 0
    while time.monotonic() < until and not stop.is_set():
        seq += 1
        sock.send(encode_velocity_command(VelocityCommand(seq, time.monotonic(), velocity)))
        time.sleep(0.05)
    sock.close(linger=0)
    context.term()


def test_stale_remote_command_stops_the_robot(tmp_path):
    """Teleop sends 0.3 m/s, then goes silent: the command goes stale (0.5 s robot time)
    and the robot comes to a stop, standing."""
    text = link_text() + "\ncommand: !Remote {}\nduration: 6.0"
    scenario = load_scenario(WALK, text=text)
    stop = threading.Event()
    rate = scenario.hardware.real_time_rate
    # The teleop talks until 3.0 s of robot time (robot clock: rate x wall).
    teleop = threading.Thread(
        target=publish_velocity,
        args=(
            scenario.hardware.remote_command_endpoint,
            [0.3, 0.0, 0.0],
            time.monotonic() + 3.0 / rate,
            stop,
        ),
    )
    with Bridge(tmp_path, WALK, text, "--window-start", "5.0", "--duration", "6.0") as bridge:
        teleop.start()
        try:
            run = run_walk_on_hardware(scenario)
            controller = run.metrics
        finally:
            stop.set()
            teleop.join()
    robot = bridge.metrics()
    print(json.dumps({k: controller[k] for k in ("safety", "station", "wbc")}))
    assert controller["safety"]["final_mode"] == "STAND_STILL"
    assert controller["safety"]["transitions"][-1]["cause"] == "STALE_COMMAND"
    assert controller["safety"]["seconds_in_mode"]["DAMPING"] == 0.0
    assert not robot["fell"]
    assert abs(robot["mean_velocity_mps"][0]) < 0.03  # stopped over the last second
    assert controller["estimated_travel_m"] > 0.2  # it walked while the teleop talked


def test_freeze_while_walking_damps_stands_up_again_and_walks_on(tmp_path):
    """The supervisor end to end: a 0.3 s freeze of the state stream mid-walk. The robot
    stops, collapses in damping, stands up again once the link is healthy (its PD on the
    drives, so the link's delay cannot rock it) and walks on (robot-clock figures)."""
    duration = 11.0
    text = link_text() + f"\nduration: {duration}"
    scenario = load_scenario(WALK, text=text)
    args = ("--duration", str(duration), "--freeze-at", "2.5", "--freeze-duration", "0.3")
    with Bridge(tmp_path, WALK, text, *args) as bridge:
        run = run_walk_on_hardware(scenario)
        controller = run.metrics
    robot = bridge.metrics()
    safety = controller["safety"]
    print(json.dumps(safety))
    # The freeze on the robot's clock: the link stamps each fault's onset with the
    # robot's time (extrapolated from the newest state), which compares with the
    # freeze's 2.5 s whatever the offset between the two processes' clocks (the
    # controller's may run behind the robot's by up to max_clock_lag, or ahead of a
    # simulated robot that fell a little behind its own schedule).
    (freeze, *_) = [f for f in controller["station"]["fault_log"] if f["onset_s"] > 1.0]
    assert freeze["code"] == "STALE_STATE", freeze
    assert 2.5 < freeze["onset_s"] <= 2.5 + scenario.hardware.state_timeout + 0.05, freeze
    # The rest in the controller's own clock, from its station_fault log.
    times, fault = run.logs["station_fault"]
    faulted = (fault[:, 0] != LinkFault.OK) & (times > 1.0)
    fault_seen = times[faulted][0]
    healthy_again = times[~faulted & (times > fault_seen)][0]
    after = [
        (tr["t"], tr["mode"], tr["cause"])
        for tr in safety["transitions"]
        if tr["t"] >= fault_seen - 1e-9
    ]
    assert [mode for _, mode, _ in after] == [
        "STAND_STILL",
        "DAMPING",
        "RECOVERING",
        "STAND_STILL",
        "WALKING",
    ]
    (stand_still, _, cause), (damping, _, _), (recovering, _, _) = after[:3]
    assert cause == "STATION_FAULT" and stand_still == pytest.approx(fault_seen, abs=0.003)
    assert damping - stand_still == pytest.approx(0.1, abs=0.02)
    # Healthy again after the 0.3 s freeze: the re-stand waits for resume_delay (0.5 s)
    # of health.
    assert recovering >= healthy_again + scenario.safety.resume_delay - 0.01
    assert robot["link"]["damping_after_freeze_robot_ms"] < 50.0
    # Walking only from a re-stand that holds its stance with the body still, then
    # resume_delay of standing still; and then the robot travels on.
    assert after[3][2] == "STANCE_HELD" and after[4][2] == "HEALTHY"
    resumed = after[4][0]
    assert resumed - after[3][0] == pytest.approx(scenario.safety.resume_delay, abs=0.01)
    times, estimate = run.logs["body_state_estimate"]
    start, end = estimate[np.searchsorted(times, resumed), POSITION], estimate[-1, POSITION]
    travel = float(np.linalg.norm(end[:2] - start[:2]))
    print(f"walking again at {resumed:.2f} s; travelled {travel:.3f} m after")
    assert travel >= 0.3
    assert safety["final_mode"] == "WALKING"


def test_hand_over_waits_for_a_stance_that_holds_however_long_the_stand_up_takes(tmp_path):
    """The controller's scenario says the robot starts standing (a 0.6 s stand-up); the
    robot in fact lies on its belly (a 4.4 s stand-up). The walking controller takes the
    joints only once the stand-up reports that it holds its stance, the body still."""
    duration = 7.0
    text = link_text() + f"\nduration: {duration}"
    scenario = load_scenario(WALK, text=text)
    assert scenario.initial_pose.kind == "standing"
    robot_text = text + "\ninitial_pose: {kind: lying}"
    args = ("--duration", str(duration), "--window-start", str(duration - 0.5))
    with Bridge(tmp_path, WALK, robot_text, *args) as bridge:
        run = run_walk_on_hardware(scenario)
    robot = bridge.metrics()
    transitions = [(tr["mode"], tr["cause"]) for tr in run.metrics["safety"]["transitions"]]
    print(run.metrics["safety"]["transitions"], run.phases)
    assert transitions == [
        ("STANDING_UP", "START"),
        ("STAND_STILL", "STANCE_HELD"),
        ("WALKING", "HEALTHY"),
    ]
    held, handover = run.phases.standup_held, run.phases.handover
    assert held > 4.0  # the lying plan, not the 0.6 s the scenario's pose suggests
    assert handover >= held + HOLD_BEFORE_WALKING - 1e-9
    assert run.metrics["station"]["fault_log"] == []
    assert run.metrics["wbc"]["failed_solves"] == 0
    assert not robot["fell"]


def test_command_line_entry_points_are_installed():
    scripts = Path(sys.executable).parent
    for name in ("smartgait-bridge", "smartgait-teleop", "smartgait-keys"):
        assert (scripts / name).exists(), f"{name}: reinstall with pip install -e ."
    result = subprocess.run(
        [str(scripts / "smartgait-teleop")], stdin=subprocess.DEVNULL, capture_output=True
    )
    assert result.returncode == 2 and b"needs a terminal" in result.stderr


def test_teleop_keys_step_and_limit_the_command():
    from smartgait.hardware.teleop import apply_key

    steps, limits = np.array([0.1, 0.1, 0.2]), np.array([0.3, 0.2, 0.4])
    v = np.zeros(3)
    for key in "wwwwa":
        v, done = apply_key(v, key, steps, limits)
    np.testing.assert_allclose(v, [0.3, 0.1, 0.0])  # vx held at its limit
    v, done = apply_key(v, " ", steps, limits)
    assert not done and not v.any()
    assert apply_key(v, "x", steps, limits)[1]
