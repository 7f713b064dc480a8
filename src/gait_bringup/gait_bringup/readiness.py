"""Is the node chain matched end to end? The graph says who exists; each node's /diagnostics says who it matched.

A harness that plays into the graph (``demo``, the live runs, the soak, the benches) must not start before
every link is matched: the streams are volatile, so what a node publishes before DDS has matched a reader is
never delivered to it. The ROS graph shows an endpoint as soon as its node is discovered, and the matching
can trail it by seconds on a loaded machine (measured: the keyframes node had matched 1 of the 2 readers of
gait/cycle when it published its first cycle; the fitter's first cycle came 1.6 s later, for frame 27). The graph cannot show the other processes' side of a match, so every stage node
reports its matched counts on /diagnostics (:func:`gait_common.node_util.matched_counts`) and
:class:`ChainWatch` compares them with the graph.
"""

from __future__ import annotations

import threading

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSCompatibility, qos_check_compatible

from gait_common.node_util import MATCHED_PUBLISHERS, MATCHED_SUBSCRIBERS

#: The stage nodes of the chain, by node name.
CHAIN_NODES = ('gait_tracker', 'gait_keyframes', 'gait_fitter')


class ChainWatch:
    """Follows the stage nodes' /diagnostics on ``node`` (which the caller spins) and says what is unmatched.

    :meth:`unmatched` is empty when each node has reported, the graph lists each endpoint a node reports on the
    topics asked about, and each has matched at least as many endpoints as the graph now lists on the other
    side with a compatible QoS (a best-effort writer never matches a reliable reader, and must not be waited
    for). A process that has just joined may not see every endpoint of the nodes yet; without the second
    condition it could count the peers of an endpoint it does not see, zero, as all matched. The reports are at
    most a diagnostics period (1 s) old, and the graph only grows while a harness starts up, so a report that
    covers the graph now covered it then.
    """

    def __init__(self, node, nodes: tuple[str, ...] = CHAIN_NODES) -> None:
        self.node = node
        self.nodes = tuple(nodes)
        self._lock = threading.Lock()
        self._reports: dict[str, dict[str, str]] = {}
        self.sub = node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name in self.nodes:
                with self._lock:
                    self._reports[st.name] = {kv.key: kv.value for kv in st.values}

    def unmatched(self, topics) -> list[str]:
        """Each node not heard from yet, and each of its endpoints on ``topics`` (resolved names, such as
        ``/gait/cycle``) that has matched fewer endpoints than the graph lists on the other side."""
        wanted = set(topics)
        with self._lock:
            reports = dict(self._reports)
        problems: list[str] = []
        for name in self.nodes:
            report = reports.get(name)
            if report is None:
                problems.append(f'{name}: no /diagnostics received yet')
                continue
            for key, value in report.items():
                for prefix, writes, other in ((MATCHED_SUBSCRIBERS, True, 'readers'),
                                              (MATCHED_PUBLISHERS, False, 'writers')):
                    topic = key[len(prefix):]
                    if not key.startswith(prefix) or topic not in wanted:
                        continue
                    listed = self.compatible_peers(name, topic, writes=writes)
                    if listed is None:
                        # this process's graph does not show the endpoint yet: nor, maybe, its peers
                        problems.append(f'{name}: its {"publisher" if writes else "subscription"} on {topic} '
                                        'is not in the graph yet')
                    elif int(value) < listed:
                        problems.append(f'{name}: {topic} matched to {value} of the {listed} {other} in the graph')
        return problems

    def compatible_peers(self, name: str, topic: str, *, writes: bool) -> int | None:
        """How many endpoints of other nodes on ``topic`` the graph lists that can match ``name``'s endpoint
        there (its publisher if ``writes``, else its subscription); None when the graph does not list that
        endpoint itself yet."""
        pubs = self.node.get_publishers_info_by_topic(topic)
        subs = self.node.get_subscriptions_info_by_topic(topic)
        own, peers = (pubs, subs) if writes else (subs, pubs)
        mine = [e.qos_profile for e in own if e.node_name == name]
        if not mine:
            return None
        n = 0
        for e in peers:
            if e.node_name == name:
                continue
            writer, reader = (mine[0], e.qos_profile) if writes else (e.qos_profile, mine[0])
            if qos_check_compatible(writer, reader)[0] != QoSCompatibility.ERROR:
                n += 1
        return n


def chain_topics() -> tuple[str, ...]:
    """The resolved names of the chain's streams (inputs, links between the nodes, outputs)."""
    from gait_common import names

    return tuple('/' + t for t in (names.TOPIC_IMAGE, names.TOPIC_MASK, names.TOPIC_CAMERA_INFO, names.TOPIC_TRACKS,
                                   names.TOPIC_CYCLE, names.TOPIC_KEY_FRAMES, names.TOPIC_FOOTPRINTS,
                                   names.TOPIC_JOINT_STATES, names.TOPIC_MODEL_MASK, names.TOPIC_STATUS,
                                   names.TOPIC_MARKERS, names.TOPIC_ROBOT_DESCRIPTION))


def wait_for_chain(node, timeout_s: float, *, spin=None, topics=None) -> list[str]:
    """Spin ``node`` until the chain is matched end to end, as :class:`ChainWatch` sees it, and ``node``'s own
    publishers on the chain's topics have matched every compatible reader the graph lists.

    Returns what is still unmatched when ``timeout_s`` runs out (empty: ready). ``spin()`` runs the node's
    callbacks once (default: ``rclpy.spin_once(node, timeout_sec=0.05)``).
    """
    import time

    if spin is None:
        import rclpy

        def spin() -> None:
            rclpy.spin_once(node, timeout_sec=0.05)

    wanted = tuple(topics or chain_topics())
    watch = ChainWatch(node)
    deadline = time.monotonic() + timeout_s
    while True:
        spin()
        left = watch.unmatched(wanted)
        name = node.get_name()
        for pub in node.publishers:
            if pub.topic_name in wanted:
                listed = watch.compatible_peers(name, pub.topic_name, writes=True)
                if listed is None:
                    left.append(f'{name}: its publisher on {pub.topic_name} is not in the graph yet')
                elif pub.get_subscription_count() < listed:
                    left.append(f'{name}: {pub.topic_name} matched to {pub.get_subscription_count()} of the '
                                f'{listed} readers in the graph')
        if not left or time.monotonic() > deadline:
            return left
