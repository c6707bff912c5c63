"""Scenario loading: defaults, files, overrides, and errors that name the field."""

from pathlib import Path

import pytest

from smartgait.scenario import ScenarioError, load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "diagrams" / "scenarios"


def test_defaults_are_the_documented_physics():
    scenario = load_scenario()
    assert scenario.plant_config.time_step == 0.001
    assert scenario.plant_config.discrete_contact_approximation == "sap"
    assert scenario.terrain.friction == 0.8


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_scenario_loads(path):
    load_scenario(filename=path)


def test_text_overrides_the_file():
    scenario = load_scenario(
        filename=SCENARIOS / "stand_kick.yaml",
        text="duration: 2.5\ndisturbances: {body_kicks: [{time: 0.5, impulse: 3.0}]}",
    )
    assert scenario.duration == 2.5
    assert scenario.disturbances.body_kicks[0].impulse == 3.0
    assert scenario.initial_pose.kind == "standing"  # from the file, untouched


@pytest.mark.parametrize(
    "text, message",
    [
        ("durration: 2", "scenario: unknown field 'durration'"),
        ("terrain: {trench: {widht: 0.3}}", "terrain.trench: unknown field 'widht'"),
        ("duration: fast", "duration: expected a number, got 'fast'"),
        ("terrain: {boxes: [{size: [1, 1]}]}", r"terrain.boxes\[0\].size = \[1.0, 1.0\]"),
        ("terrain: {trench: {width: -0.25}}", "terrain.trench.width = -0.25: must be > 0"),
        ("initial_pose: {kind: sitting}", "initial_pose.kind = 'sitting'"),
        ("plant_config: {time_step: oops}", "plant_config.time_step: expected a number"),
        (
            "disturbances: {body_kicks: [{duration: 0.0001}]}",
            "duration = 0.0001: must be at least the plant time step",
        ),
        (
            "disturbances: {foot_drags: [{start: 2.0, end: 1.0}]}",
            r"foot_drags\[0\].end = 1.0: must be after start = 2.0",
        ),
        ("terrain: {slope: {angle: 1.6}}", r"terrain.slope.angle = 1.6: must be in \[0, 1.5708\)"),
        ("terrain: {slope: {angle: -0.1}}", r"terrain.slope.angle = -0.1: must be in \[0, "),
        ("terrain: {slope: {angel: 0.2}}", "terrain.slope: unknown field 'angel'"),
        (
            "controller: {foot_force_estimate: 1}",
            "controller.foot_force_estimate: expected true or false, got 1",
        ),
        ("terrain: {slope: {origin: [1.0]}}", r"terrain.slope.origin = \[1.0\]: must have 2"),
        (
            "terrain: {slope: {}, trench: {}}",
            "terrain.slope: cannot be combined with terrain.trench",
        ),
        # Beyond the robot's walking limits (its parameter file's `walking`).
        (
            "command: !Constant {velocity: [1.0, 0, 0]}",
            r"command.velocity\[0\] \(vx\) = 1.0: beyond the robot's "
            r"walking.max_forward_speed = 0.9",
        ),
        (
            "command: !Constant {velocity: [-1.0, 0, 0]}",
            r"\(vx\) = -1.0: beyond the robot's walking.max_backward_speed = 0.9",
        ),
        (
            "command: !Profile {segments: [{velocity: [0.2, 0, 0]}, {velocity: [0, 0.5, 0]}, "
            "{velocity: [-0.9, 0, 0]}, {velocity: [0.95, 0, 0]}]}",
            r"command.segments\[3\].velocity\[0\] \(vx\) = 0.95: beyond the robot's "
            "walking.max_forward_speed",
        ),
        (
            "command: !Stroll {max_velocity: [1.0, 0.5, 2.0]}",
            r"command.max_velocity\[2\] \(yaw rate\) = 2.0: a !Stroll draws yaw rate targets up "
            r"to 1.2 .*beyond the robot's walking.max_yaw_rate = 1.0",
        ),
        (
            "command: !Constant {velocity: [0.8, 0.3, -0.5]}",
            r"command.velocity = \[0.8, 0.3, -0.5\]: its shares of the robot's walking limits "
            r"sum to 1.99, beyond walking.max_combined_share = 1.6",
        ),
    ],
)
def test_bad_values_are_rejected_naming_the_field(text, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(text=text)


def test_a_strolls_targets_stay_within_the_robots_combined_limit(robot):
    from smartgait.control.commands import command_targets

    walking = robot.params.walking
    stroll = load_scenario(text="command: !Stroll {segment_time: 0.5}\nduration: 600").command
    targets = [target for _, target in command_targets(stroll, 600.0, 3, walking)]
    shares = [walking.combined_share(target) for target in targets]
    assert max(shares) == pytest.approx(walking.max_combined_share)  # some scaled back
    assert all(share <= walking.max_combined_share + 1e-9 for share in shares)


def test_commands_at_the_robots_walking_limits_load(robot):
    walking = robot.params.walking
    load_scenario(text=f"command: !Constant {{velocity: [{walking.max_forward_speed}, 0, 0]}}")
    load_scenario(text=f"command: !Constant {{velocity: [{-walking.max_backward_speed}, 0, 0]}}")
    # The stroll's default limits draw within 60% of them.
    load_scenario(text="command: !Stroll {}")


def test_unknown_leg_is_rejected_at_load():
    with pytest.raises(ScenarioError, match=r"foot_drags\[0\].leg = 'XR': not a leg.*BR, BL"):
        load_scenario(text="disturbances: {foot_drags: [{leg: XR}]}")


@pytest.mark.parametrize(
    "text, message",
    [
        ("command: {kind: stroll}", r"command.kind: .* `command: !Stroll \{segment_time: 2.5\}`"),
        (
            "command: {stroll_segment_time: 3}",
            r"command.stroll_segment_time: write `command: !Stroll",
        ),
        ("command: {profile: []}", r"command.profile: write `command: !Profile \{segments"),
        (
            "gait: {period_duty: fixed}",
            r"gait.period_duty = 'fixed': .* `period_duty: !Fixed \{\}`",
        ),
        ("gait: {period: 0.5}", r"gait.period: write `gait: \{period_duty: !Fixed"),
        ("gait: {period_duty_table: t.json}", r"gait.period_duty_table: write .*!Table \{file"),
        ("gait: {swing_trajectory: cycloid}", r"`swing_trajectory: !Cycloid \{\}`"),
        ("gait: {swing_library: l.npz}", r"gait.swing_library: write .*!Optimized \{library"),
        ("hardware: {damping_gain: 3}", r"hardware.damping_gain: .*actuator.safe_damping"),
        ("command: !Walk {}", r"command: unknown variant !Walk \(one of !Constant, !Profile"),
        ("command: !Profile {}", r"command.segments: a !Profile needs at least one segment"),
        ("command: !Stroll {segment_time: 0}", r"command.segment_time = 0.0: must be > 0"),
        ("gait: {period_duty: !Fixed {duty: 1.2}}", r"gait.period_duty.duty = 1.2: must be in"),
        ("terrain: !Fixed {}", r"terrain: takes no tag \(!Fixed\)"),
        ("command: null", r"command: needs a variant, e.g. `!Constant \{\}`"),
        ("gait: {period_duty: null}", r"gait.period_duty: needs a variant"),
        ("command: {_tag: '!Stroll'}", r"command: unknown field '_tag'"),
        ("command: !Stroll {velocity: [0.2, 0, 0]}", r"command.velocity: a field of !Constant"),
        ("controller: {body_weight: .nan}", r"controller.body_weight = nan: must be a finite"),
        ("controller: {swing_kp: -5}", r"controller.swing_kp = -5.0: must be in \[0, 62500\]"),
        (
            "controller: {regularization: -1.0}",
            r"controller.regularization = -1.0: must be in \[1e-08, 1\]",
        ),
        ("terrain: {trench: {extent: .nan}}", r"terrain.trench.extent = nan: must be a finite"),
        (
            "controller: {swing_kp: 1e12}",
            r"controller.swing_kp = 1000000000000.0: must be in \[0, 62500\]",
        ),
        ("controller: {body_kd: [20, 20, 600]}", r"controller.body_kd\[2\] = 600.*\[0, 500\]"),
        ("controller: {regularization: 1e-300}", r"controller.regularization = 1e-300: must be"),
        (
            "controller: {body_weight: 1e9}",
            r"controller.body_weight = 1000000000.0: must be in \[0.001, 10000\]",
        ),
        ("controller: {min_normal_force: 100}", r"controller.min_normal_force = 100.*\[0, 50\]"),
        (
            "command: !Constant {max_velocity: [1e9, 0.5, 1]}",
            r"command.max_velocity\[0\] = 1000000000.0: must be in \[0, 10\]",
        ),
        ("command: !Stroll {max_acceleration: [1, 1e9, 2]}", r"command.max_acceleration\[1\]"),
        (
            "plant_config: {time_step: 0.002}",
            r"time_step = 0.002 s: the robot's imu sample at 1000 Hz .* whole number of plant",
        ),
        (
            "controller: {rate: 2000}\nplant_config: {time_step: 0.0005}",
            r"faster than the robot's imu",
        ),
        ("duration: 3.0\nduration: 4.0", r"line 2: 'duration' is given twice .*first on line 1"),
        ("terrain: {friction: 0.5, friction: 0.9}", r"'friction' is given twice in one mapping"),
        ("command: !Stroll {segment_time: 1e300}", r"command.segment_time = 1e\+300: must be"),
        (
            "command: !Profile {segments: [{duration: 1e300}]}",
            r"command.segments\[0\].duration = 1e\+300: must be in \[0, 86400\]",
        ),
        ("initial_pose: {yaw: 1e300}", r"initial_pose.yaw = 1e\+300: must be in \[-6.28319"),
        (
            "initial_pose: {joint_noise: 2.0}",
            r"initial_pose.joint_noise = 2.0: must be in \[0, 0.5",
        ),
        ("gait: {period_duty: !Fixed {period: 1e-9}}", r"period = 1e-09: must be in \[0.1, 10.0\]"),
    ],
)
def test_old_spellings_and_bad_variants_name_the_new_spelling(text, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(text=text)


def test_variants_are_tags_and_an_untagged_layer_edits_the_variant_in_force(tmp_path):
    from smartgait.scenario import Constant, Cycloid, Fixed, Stroll, Table

    default = load_scenario()
    assert isinstance(default.command, Constant) and isinstance(default.gait.period_duty, Table)
    path = tmp_path / "s.yaml"
    path.write_text(
        "command: !Stroll {segment_time: 3.0, max_velocity: [0.5, 0.3, 0.6]}\n"
        "gait: {period_duty: !Fixed {period: 0.5}, swing_trajectory: !Cycloid {}}\n"
    )
    scenario = load_scenario(filename=path, text="command: {segment_time: 4.0}")
    assert scenario.command == Stroll(max_velocity=[0.5, 0.3, 0.6], segment_time=4.0)
    assert scenario.gait.period_duty == Fixed(period=0.5, duty=0.55)
    assert isinstance(scenario.gait.swing_trajectory, Cycloid)
    switched = load_scenario(filename=path, text="command: !Constant {velocity: [0.2, 0, 0]}")
    # A switch of variant keeps what the variants share: the file's limits.
    assert switched.command == Constant(max_velocity=[0.5, 0.3, 0.6], velocity=[0.2, 0.0, 0.0])
    # Floats written without a dot are numbers (YAML 1.1 would read a string).
    assert (
        load_scenario(text="controller: {regularization: 1e-4}").controller.regularization == 1e-4
    )


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(filename=tmp_path / "nope.yaml")
