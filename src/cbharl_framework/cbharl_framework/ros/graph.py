"""Names and QoS profiles of the ROS 2 graph: the one module that spells them.

Every node, test and tool takes topic and service names and QoS from here, so a
publisher and its subscribers cannot drift apart. Absolute names are global; the
relative per-robot names resolve inside the robot's namespace
(:func:`robot_namespace`), and ``~/`` names inside the simulator node.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from cbharl_sim.vocabulary import N_ATTACKERS, ROBOT_NAMES

# Topics (message types and QoS in docs/graph-and-launcher.md, section "Graph").
FIELD_STATE = "/field_state"  # cbharl_msgs/msg/FieldState, one per simulator tick
TRIAL_RESULT = "/trial_result"  # cbharl_msgs/msg/TrialResult, one per trial
FIELD_MARKERS = "/field_markers"  # visualization_msgs/msg/MarkerArray, the field drawn for viewers
CLOCK = "/clock"  # rosgraph_msgs/msg/Clock, simulated time
DIAGNOSTICS = "/diagnostics"  # diagnostic_msgs/msg/DiagnosticArray
COMMAND = "command"  # per robot, relative: cbharl_msgs/msg/RobotCommand
LEARNING_STATS = "learning_stats"  # per robot, relative: cbharl_msgs/msg/LearningStats, one per trial per learner
CASE_SUGGESTION = "/case_suggestion"  # cbharl_msgs/msg/CaseSuggestion, by the CBR node: per deciding state, the team's suggestions

# Services.
RETRIEVE_CASE = "/retrieve_case"  # cbharl_msgs/srv/RetrieveCase, served by the CBR node
#: The nodes' names (a learner's namespace is its robot's: /attacker1/learner).
SIMULATOR_NODE, RETRIEVAL_NODE, LEARNER_NODE = "simulator", "retrieval", "learner"
RECORDER_NODE, FOXGLOVE_NODE = "recorder", "foxglove_bridge"  # the tools that take every topic (cbharl_sim.ros.topics)
RESET_TRIAL = "~/reset_trial"  # cbharl_msgs/srv/ResetTrial, private to the simulator
PAUSE = "~/pause"  # private to the simulator
RESUME = "~/resume"  # private to the simulator

# Reliable everywhere a lost message would change a learning run; depths cover a
# burst while a subscriber is busy, volatile because late joiners start fresh.

#: A dropped state would stall a robot that must decide in it. Lockstep with
#: publish_every_tick sends thousands per second: a slower subscriber keeps every
#: state up to this backlog (measured: 20 lost half of a trial's states).
FIELD_STATE_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
)

#: A dropped command leaves its robot idle; at most a few are in flight per robot.
#: (Keep last, not keep all, for publishers: a reliable keep-all writer whose reader
#: stops acknowledging, e.g. a simulator SIGKILLed but not yet timed out by discovery,
#: fills up after 5,000 messages and then fails to publish.)
COMMAND_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
)

#: A lost suggestion makes a lockstep learner fall back to /retrieve_case after its
#: retry_period; one message per deciding state, read at once by two learners.
CASE_SUGGESTION_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
)

#: The simulator's queue of incoming commands keeps all: a burst on a command topic
#: (a misbehaving publisher) must not push a learner's command out of it before the
#: simulator reads it; reliable flow control bounds the backlog instead (measured:
#: 10,000 commands sent at once by a keep-all writer all arrive; into keep last 10, 2% did).
COMMAND_QUEUE_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_ALL,
)

#: Every trial counts in the learning curves; trials can end in fast bursts. Transient local: a
#: subscription that matches a (respawned) simulator after its first trials still gets them.
TRIAL_RESULT_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
)

#: A viewer that starts late must still get the latest drawing (latched).
MARKERS_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
)

#: Exactly what rclpy's TimeSource subscribes with (rclpy/time_source.py): only the latest time matters.
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)

#: Diagnostics are periodic status; reliable so a one-off error is not lost.
DIAGNOSTICS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, depth=10)

#: Statistics feed the learning curves; a deep queue absorbs a burst of trials. Transient
#: local: a learner's first statistics can go out before the launcher's subscription has
#: matched its publisher (in lockstep the first trial starts as soon as the learners do).
LEARNING_STATS_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
)


def robot_namespace(robot_name: str, graph_namespace: str = "") -> str:
    """The namespace of one robot: ``/attacker1``, or ``/field2/attacker1`` inside ``graph_namespace``.

    Its relative topics (:data:`COMMAND`, :data:`LEARNING_STATS`) resolve under it.
    """
    if not robot_name or "/" in robot_name:
        raise ValueError(f"robot name {robot_name!r} must be one non-empty name without '/'")
    parts = [part for part in graph_namespace.split("/") if part]
    return "/" + "/".join([*parts, robot_name])


#: How a node uses a name in :func:`wiring`.
PUBLISHES, SUBSCRIBES, SERVES, CALLS = "publishes", "subscribes", "serves", "calls"
ATTACKER_NAMES = ("attacker1", "attacker2")


def wiring(cases: bool = True) -> list[tuple[str, str, str]]:
    """The graph ``cbharl-launch`` starts (no namespace), as ``(node, how, name)`` with absolute names.

    ``cases``: an algorithm that asks the retrieval service (``cbhaql``, ``cbr``). Parameter services,
    ``/rosout`` and ``/parameter_events`` are left out (every node has them). README's picture of the
    graph is drawn from this (``tools/gen_graph_diagram.py``) and ``tests/test_graph_wiring.py`` checks
    it against a running graph, so the two cannot drift apart.
    """
    sim = f"/{SIMULATOR_NODE}"
    edges = [(sim, PUBLISHES, name) for name in (FIELD_STATE, TRIAL_RESULT, CLOCK, FIELD_MARKERS, DIAGNOSTICS)]
    edges += [(sim, SUBSCRIBES, TRIAL_RESULT)]  # another simulator's results: two graphs in one domain
    edges += [(sim, SERVES, f"{sim}/{name[2:]}") for name in (RESET_TRIAL, PAUSE, RESUME)]
    edges += [("/launcher", SUBSCRIBES, DIAGNOSTICS)]  # its stall watch
    edges += [("/launcher", SUBSCRIBES, TRIAL_RESULT), ("/launcher", CALLS, f"{sim}/{PAUSE[2:]}"),
              ("/launcher", CALLS, f"{sim}/{RESUME[2:]}")]  # fmt: skip
    for robot in ATTACKER_NAMES:
        ns = robot_namespace(robot)
        learner = f"{ns}/{LEARNER_NODE}"
        edges += [(sim, SUBSCRIBES, f"{ns}/{COMMAND}"), (learner, PUBLISHES, f"{ns}/{COMMAND}")]
        edges += [(learner, SUBSCRIBES, FIELD_STATE), (learner, PUBLISHES, DIAGNOSTICS)]
        edges += [(learner, PUBLISHES, f"{ns}/{LEARNING_STATS}"), (learner, SUBSCRIBES, f"{ns}/{LEARNING_STATS}")]
        edges += [("/launcher", SUBSCRIBES, f"{ns}/{LEARNING_STATS}")]
        if cases:
            edges += [(learner, SUBSCRIBES, CASE_SUGGESTION), (learner, CALLS, RETRIEVE_CASE)]
    if cases:
        retrieval = f"/{RETRIEVAL_NODE}"
        # (The launcher's client of /retrieve_case only waits for the service at start-up, then goes.)
        edges += [(retrieval, SUBSCRIBES, FIELD_STATE), (retrieval, PUBLISHES, CASE_SUGGESTION),
                  (retrieval, SERVES, RETRIEVE_CASE)]  # fmt: skip
    return edges


#: Every topic of the graph with its type and QoS, by name: absolute, or (``ROBOT_TOPICS``) relative to an
#: attacker's namespace. A recorder or viewer subscribes them at start, before anything publishes.
GRAPH_TOPICS = {
    FIELD_STATE: ("cbharl_msgs/msg/FieldState", FIELD_STATE_QOS),
    TRIAL_RESULT: ("cbharl_msgs/msg/TrialResult", TRIAL_RESULT_QOS),
    FIELD_MARKERS: ("visualization_msgs/msg/MarkerArray", MARKERS_QOS),
    CLOCK: ("rosgraph_msgs/msg/Clock", CLOCK_QOS),
    DIAGNOSTICS: ("diagnostic_msgs/msg/DiagnosticArray", DIAGNOSTICS_QOS),
    CASE_SUGGESTION: ("cbharl_msgs/msg/CaseSuggestion", CASE_SUGGESTION_QOS),
}
ROBOT_TOPICS = {
    COMMAND: ("cbharl_msgs/msg/RobotCommand", COMMAND_QOS),
    LEARNING_STATS: ("cbharl_msgs/msg/LearningStats", LEARNING_STATS_QOS),
}


def graph_topics() -> list[tuple[str, str, QoSProfile]]:
    """``(name, type, QoS)`` of every topic of the graph; the attackers' names relative (``attacker1/command``)."""
    robots = [(f"{robot}/{name}", kind, qos) for robot in ROBOT_NAMES[:N_ATTACKERS] for name, (kind, qos) in ROBOT_TOPICS.items()]
    return [(name, kind, qos) for name, (kind, qos) in GRAPH_TOPICS.items()] + robots
