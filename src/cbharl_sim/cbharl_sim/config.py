"""The simulator's tunable numbers, declared once, and the field's fixed geometry.

:class:`SimConfig` holds every tunable of the rules core (speeds, noise, home
regions, time limit): the simulator node declares each as a ROS parameter with
its description and range, the experiment engine reads it directly.
The defaults marked *calibrated* were tuned once, on the CBR row of the paper's
Table 4 only (``tools/calibrate.py``); after that they are frozen.

:data:`FIELD` holds the 2005 Four-Legged League geometry: rules, not tunables.

Units: metres, seconds, radians (REP 103). Frame ``field``: origin at the centre
spot, x along the length, y to the left of +x.
"""

from __future__ import annotations

import dataclasses

from cbharl_framework.settings import setting


@dataclasses.dataclass(frozen=True)
class FieldGeometry:
    """The 2005 RoboCup Four-Legged League field (domain notes, "Field")."""

    half_length: float = 2.7  # playing area 5.4 m long, inside the lines
    half_width: float = 1.8  # playing area 3.6 m wide
    carpet_half_length: float = 3.0  # carpet 6 m x 4 m: robots may stand beyond the lines
    carpet_half_width: float = 2.0
    goal_half_width: float = 0.4  # goal 0.80 m wide ...
    goal_depth: float = 0.3  # ... and 0.30 m deep
    penalty_half_width: float = 0.65  # penalty area ("goal box") 1.30 m wide ...
    penalty_depth: float = 0.65  # ... and 0.65 m deep
    centre_circle_radius: float = 0.18
    ball_radius: float = 0.042
    robot_radius: float = 0.12  # an ERS-7 (0.18 x 0.32 m) as a disc, for contacts
    close_margin: float = 0.25  # "close": within 0.25 m outside a post (paper, section 6)


FIELD = FieldGeometry()


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Every tunable of the soccer rules core (see :mod:`cbharl_sim.soccer`)."""

    dt: float = setting(0.05, "Length of one simulator tick [s]", low=0.005, high=0.05, read_only=True)
    time_limit: float = setting(60.0, "Simulated time after which a trial ends as timeout [s]", low=5.0, high=600.0)
    # Attackers' locomotion (AIBO ERS-7 order of magnitude).
    walk_speed: float = setting(0.3, "Attackers' forward walking speed [m/s]", low=0.05, high=0.5)
    turn_rate: float = setting(2.0, "Attackers' turning rate, walking or turning with the ball [rad/s]", low=0.5, high=6.0)
    dribble_speed: float = setting(0.2, "Walking speed while dribbling the ball [m/s]", low=0.05, high=0.4)
    dribble_distance: float = setting(0.8, "Distance one DRIBBLE_TO_GOAL covers at most [m]", low=0.2, high=3.0)
    dribble_stop_distance: float = setting(
        0.9, "DRIBBLE_TO_GOAL ends when the ball is this close to the goal centre [m]", low=0.3, high=2.0
    )
    dodge_distance: float = setting(0.5, "Distance one DODGE_LEFT/RIGHT covers [m]", low=0.1, high=2.0)
    dodge_angle: float = setting(0.7854, "Angle of a dodge off the line to the goal [rad]", low=0.2, high=1.5708)
    blocked_after: float = setting(
        2.0, "A dribble or dodge fails as blocked if after this time it made < 25% of its expected progress [s]",
        low=0.5, high=10.0,
    )
    dribble_loss_rate: float = setting(
        0.0211, "Rate at which a dribbling robot loses the ball [1/s] (probability per tick = rate * dt) (calibrated)", low=0.0, high=5.0
    )
    # Taking the ball.
    grab_reach: float = setting(0.05, "Gap between robot and ball at which a grab is tried [m]", low=0.0, high=0.2)
    grab_success: float = setting(0.939, "Probability that a grab takes the ball (calibrated)", low=0.0, high=1.0)
    receive_probability: float = setting(
        0.4673, "Probability that an attacker traps a rolling ball that reaches it (calibrated)", low=0.0, high=1.0
    )
    receive_max_speed: float = setting(1.6, "Fastest ball an attacker can trap [m/s]", low=0.0, high=5.0)
    loose_ball_speed: float = setting(
        0.4, "Speed of a ball that gets away: a failed grab, a dribble loss, a miskick [m/s]", low=0.0, high=2.0
    )
    # Kicks and passes.
    # The kick of an AIBO ERS-7: UT Austin Villa's "Power Kick", 50 kicks measured by M. Hausknecht,
    # "Optimizing Kick: Work Log" (UT Austin, 2009; cs.utexas.edu/users/mhauskn/projects/aiboKick/worklog.html):
    # the ball came to rest 2.15 m ahead on average (SD 0.74 m, longest 4.05 m), 0.345 m SD to the side at 2 m.
    kick_speed: float = setting(
        1.47, "Mean initial speed of KICK_TO_GOAL [m/s]: an ERS-7 power kick rolls 2.15 m on average (Hausknecht 2009), "
        "which with ball_friction 0.5 m/s^2 is sqrt(2 * 0.5 * 2.15)", low=0.5, high=5.0,
    )
    pass_speed: float = setting(1.3, "Mean initial speed of PASS [m/s]", low=0.3, high=4.0)
    kick_speed_noise: float = setting(
        0.17, "Relative standard deviation of kick and pass speed: an ERS-7 power kick's distance varies by 34 % "
        "(SD 0.74 of 2.15 m, Hausknecht 2009), and distance goes with speed squared", low=0.0, high=1.0,
    )
    kick_angle_noise: float = setting(
        0.17, "Standard deviation of the kick direction [rad]: an ERS-7 power kick lands 0.345 m SD to the side "
        "at 2 m, atan(0.345 / 2) (Hausknecht 2009)", low=0.0, high=1.0,
    )
    pass_angle_noise: float = setting(0.12, "Standard deviation of the pass direction [rad]", low=0.0, high=1.0)
    miskick_probability: float = setting(
        0.0614, "Probability that a kick or pass fails and the ball dribbles off sideways (calibrated)", low=0.0, high=1.0
    )
    aim_tolerance: float = setting(0.15, "Heading error at which a turn to aim ends and the kick starts [rad]", low=0.01, high=0.5)
    kick_recovery: float = setting(0.4, "Time a kick or pass takes after the ball leaves [s]", low=0.05, high=2.0)
    # Other durations.
    wait_duration: float = setting(1.0, "Duration of WAIT [s]", low=0.1, high=5.0)
    fail_duration: float = setting(0.25, "Time an action that cannot start takes to fail [s]", low=0.05, high=2.0)
    get_ball_timeout: float = setting(8.0, "GET_BALL gives up after this time [s]", low=1.0, high=60.0)
    support_duration: float = setting(2.0, "Duration of SUPPORT (tracking the support spot) [s]", low=0.2, high=10.0)
    support_advance: float = setting(0.8, "SUPPORT spot: this far ahead of the ball, towards the goal [m]", low=0.0, high=2.0)
    support_lateral: float = setting(0.9, "SUPPORT spot: this far to the side of the ball [m]", low=0.2, high=2.0)
    # Ball.
    ball_friction: float = setting(0.5, "Deceleration of a rolling ball [m/s^2]", low=0.05, high=5.0)
    ball_restitution: float = setting(0.3, "Fraction of normal speed a ball keeps bouncing off a robot", low=0.0, high=1.0)
    # Opponents (reactive behaviours of the paper, section 6).
    defender_speed: float = setting(0.2594, "Defender's walking speed [m/s] (calibrated)", low=0.05, high=0.5)
    goalie_speed: float = setting(0.2017, "Goalie's walking speed [m/s] (calibrated)", low=0.05, high=0.5)
    goalie_depth: float = setting(
        0.4494, "While the ball is outside its area the goalie guards this far in front of its goal line [m] (calibrated)",
        low=0.12, high=0.65,
    )
    goalie_tracking: float = setting(
        0.3412, "How far the goalie follows the ball sideways while the ball is outside its area: 1 stands on the line from "
        "the ball to the goal's centre, 0 stays in front of the goal's centre, facing the ball (calibrated)", low=0.0, high=1.0,
    )
    opponent_reaction_time: float = setting(
        0.7008, "Opponents act on the ball as it was this long ago (vision and walking latency) [s] (calibrated)",
        low=0.0, high=1.0,
    )
    opponent_reach: float = setting(0.0, "Gap at which an opponent touches the ball [m] (calibrated)", low=0.0, high=0.2)
    defender_near_x: float = setting(
        1.0, "Defender's home region starts this far from the centre line, towards its goal [m]", low=0.0, high=1.5
    )
    defender_far_x: float = setting(
        1.75, "Defender's home region ends this far from the centre line [m] (< penalty area - 2 robot radii)",
        low=0.8, high=1.8,
    )
    defender_half_width: float = setting(0.9, "Half width of the defender's home region [m]", low=0.3, high=1.8)
    defender_on_field: bool = setting(
        True, "false takes the defender off the field (it stands beyond the carpet and touches nothing): for tests and "
        "baselines only, never in the paper's protocol",
    )
    clear_angle: float = setting(
        0.7854, "A defender's clearance (an AIBO kick: kick_speed and its noises) goes this far off straight back, "
        "towards the nearer touch line [rad] (decided: half-way between away from its goal and to the touch line)",
        low=0.0, high=1.5708,
    )
    steal_rate: float = setting(
        2.6771, "Rate at which the defender takes a ball held within its reach [1/s] (calibrated)", low=0.0, high=50.0
    )


@dataclasses.dataclass(frozen=True)
class SimulatorSettings:
    """How the simulator node runs the rules core (ROS parameters of node ``simulator``)."""

    mode: str = setting(
        "lockstep",
        "realtime: one tick per timer period; lockstep: as fast as possible, waiting at each decision for the commands",
        choices=("realtime", "lockstep"),
        read_only=True,
    )
    rate_hz: float = setting(
        20.0, "realtime: ticks per wall-clock second (1/dt plays at real speed; more is faster)", low=0.1, high=1000.0
    )
    seed: int = setting(0, "Run seed of the field's random streams", low=0, high=2**63 - 1, read_only=True)
    session: int = setting(0, "Session number, the second part of every stream's seed", low=0, high=1_000_000, read_only=True)
    attack_direction: int = setting(1, "+1: our attackers attack the goal at +x; -1: the goal at -x", choices=(1, -1), read_only=True)
    publish_every_tick: bool = setting(
        False, "lockstep: publish the state (and /clock) at every tick, not only at decisions and trial ends"
    )
    republish_period: float = setting(
        0.2, "lockstep: while waiting for commands, publish the pending state again this often, so that a learner that (re)starts "
        "or lost a state gets it soon [s]", low=0.05, high=60.0,
    )
    command_timeout: float = setting(
        0.5, "Wall-clock time a deciding robot may go without a command before it is reported on /diagnostics "
        "and in the log (realtime: it stands still meanwhile; lockstep: the simulator waits) [s]", low=0.05, high=60.0,
    )
    markers_hz: float = setting(5.0, "Rate of /field_markers for RViz, in wall-clock time; 0 turns them off", low=0.0, high=30.0)
    max_trials: int = setting(0, "Stop ticking after this many trials (0: never)", low=0, high=10_000_000)
    start_paused: bool = setting(
        False, "Start paused: no tick until /simulator/resume (for a graph whose nodes all start at once, in one container)",
        read_only=True,
    )
