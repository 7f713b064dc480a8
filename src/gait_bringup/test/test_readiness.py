"""ChainWatch: the stage nodes' matched counts (from /diagnostics) against the QoS-compatible graph."""

from __future__ import annotations

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.qos import qos_profile_sensor_data

from gait_bringup.readiness import CHAIN_NODES, ChainWatch, chain_topics
from gait_common.node_util import QOS_INPUT_KEEP_ALL, QOS_INPUT_RELIABLE, QOS_STREAM


@dataclass
class Endpoint:
    node_name: str
    topic: str
    writes: bool
    qos_profile: object


class Graph:
    """A node as ChainWatch uses it: one subscription, and the graph's endpoints with their QoS."""

    def __init__(self, endpoints: list[Endpoint]) -> None:
        self.endpoints = endpoints
        self.callback = None

    def create_subscription(self, _type, topic, callback, _qos):
        assert topic == '/diagnostics'
        self.callback = callback
        return object()

    def get_publishers_info_by_topic(self, topic: str) -> list[Endpoint]:
        return [e for e in self.endpoints if e.topic == topic and e.writes]

    def get_subscriptions_info_by_topic(self, topic: str) -> list[Endpoint]:
        return [e for e in self.endpoints if e.topic == topic and not e.writes]


def _diag(name: str, pairs: dict[str, int]) -> DiagnosticArray:
    values = [KeyValue(key='shed', value='0')] + [KeyValue(key=k, value=str(v)) for k, v in pairs.items()]
    return DiagnosticArray(status=[DiagnosticStatus(name=name, values=values)])


def _chain() -> list[Endpoint]:
    """A player, the three nodes and a recorder (of tracks, cycle and status), as the live harness has them."""
    e = [Endpoint('player', t, True, QOS_INPUT_RELIABLE) for t in ('/camera/image_raw', '/camera/mask')]
    e += [Endpoint('gait_tracker', '/camera/image_raw', False, QOS_INPUT_KEEP_ALL),
          Endpoint('gait_tracker', '/camera/mask', False, QOS_INPUT_KEEP_ALL),
          Endpoint('gait_tracker', '/gait/tracks', True, QOS_STREAM),
          Endpoint('gait_keyframes', '/gait/tracks', False, QOS_STREAM),
          Endpoint('gait_keyframes', '/camera/mask', False, QOS_INPUT_KEEP_ALL),
          Endpoint('gait_keyframes', '/gait/cycle', True, QOS_STREAM),
          Endpoint('gait_fitter', '/gait/cycle', False, QOS_STREAM),
          Endpoint('gait_fitter', '/camera/mask', False, QOS_INPUT_KEEP_ALL),
          Endpoint('gait_fitter', '/gait/status', True, QOS_STREAM),
          Endpoint('gait_fitter', '/gait/body_markers', True, QOS_STREAM)]
    e += [Endpoint('recorder', t, False, QOS_STREAM) for t in ('/gait/tracks', '/gait/cycle', '/gait/status')]
    return e


MATCHED = {
    'gait_tracker': {'matched_publishers:/camera/image_raw': 1, 'matched_publishers:/camera/mask': 1,
                     'matched_subscribers:/gait/tracks': 2},
    'gait_keyframes': {'matched_publishers:/gait/tracks': 1, 'matched_publishers:/camera/mask': 1,
                       'matched_subscribers:/gait/cycle': 2},
    'gait_fitter': {'matched_publishers:/gait/cycle': 1, 'matched_publishers:/camera/mask': 1,
                    'matched_subscribers:/gait/status': 1, 'matched_subscribers:/gait/body_markers': 0},
}


def test_ready_only_when_every_node_reported_every_link_matched():
    graph = Graph(_chain())
    watch = ChainWatch(graph)
    assert watch.unmatched(chain_topics()) == [f'{n}: no /diagnostics received yet' for n in CHAIN_NODES]
    graph.callback(_diag('gait_tracker', MATCHED['gait_tracker']))
    graph.callback(_diag('gait_fitter', MATCHED['gait_fitter']))
    assert watch.unmatched(chain_topics()) == ['gait_keyframes: no /diagnostics received yet']
    # The graph lists both readers of gait/cycle (fitter, recorder); the keyframes node has matched one.
    graph.callback(_diag('gait_keyframes', {**MATCHED['gait_keyframes'], 'matched_subscribers:/gait/cycle': 1}))
    assert watch.unmatched(chain_topics()) == ['gait_keyframes: /gait/cycle matched to 1 of the 2 readers in the graph']
    assert watch.unmatched(['/gait/tracks', '/camera/mask']) == [], 'only the topics asked about count'
    graph.callback(_diag('gait_keyframes', MATCHED['gait_keyframes']))  # the latest report replaces the last
    assert watch.unmatched(chain_topics()) == []


def test_a_reader_not_yet_matched_to_a_writer_is_reported_and_other_nodes_are_ignored():
    graph = Graph(_chain())
    watch = ChainWatch(graph)
    for name, pairs in MATCHED.items():
        graph.callback(_diag(name, pairs))
    graph.callback(_diag('gait_fitter', {**MATCHED['gait_fitter'], 'matched_publishers:/camera/mask': 0}))
    expected = ['gait_fitter: /camera/mask matched to 0 of the 1 writers in the graph']
    assert watch.unmatched(chain_topics()) == expected
    graph.callback(_diag('someone_else', {'matched_subscribers:/gait/status': 0}))
    assert watch.unmatched(chain_topics()) == expected


def test_endpoints_whose_qos_cannot_match_are_not_waited_for():
    # A best-effort camera publisher left in the graph can never match the nodes' reliable readers; a
    # best-effort reader of gait/status matches the fitter's reliable writer and is waited for.
    extra = [Endpoint('camera', '/camera/mask', True, qos_profile_sensor_data),
             Endpoint('viewer', '/gait/status', False, qos_profile_sensor_data)]
    graph = Graph(_chain() + extra)
    watch = ChainWatch(graph)
    for name, pairs in MATCHED.items():
        graph.callback(_diag(name, pairs))
    assert watch.unmatched(chain_topics()) == ['gait_fitter: /gait/status matched to 1 of the 2 readers in the graph']
    graph.callback(_diag('gait_fitter', {**MATCHED['gait_fitter'], 'matched_subscribers:/gait/status': 2}))
    assert watch.unmatched(chain_topics()) == []


class Pub:
    def __init__(self, topic: str, matched: int) -> None:
        self.topic_name, self.matched = topic, matched

    def get_subscription_count(self) -> int:
        return self.matched


class PlayerNode(Graph):
    """The player's own node: its name, its publishers, and the graph."""

    def __init__(self, endpoints: list[Endpoint], publishers: list[Pub]) -> None:
        super().__init__(endpoints)
        self.publishers = publishers

    def get_name(self) -> str:
        return 'player'


def test_wait_for_chain_needs_the_players_own_writers_matched_too():
    from gait_bringup.readiness import wait_for_chain

    pubs = [Pub('/camera/image_raw', 1), Pub('/camera/mask', 2)]  # the graph lists 3 readers of the mask
    node = PlayerNode(_chain(), pubs)

    def spin() -> None:  # every node's diagnostics arrive on each spin
        for name, pairs in MATCHED.items():
            node.callback(_diag(name, pairs))

    assert wait_for_chain(node, 0.2, spin=spin) == ['player: /camera/mask matched to 2 of the 3 readers in the graph']
    pubs[1].matched = 3
    assert wait_for_chain(node, 5.0, spin=spin) == []
    assert wait_for_chain(node, 0.2, spin=lambda: None) == [f'{n}: no /diagnostics received yet' for n in CHAIN_NODES]


def test_an_endpoint_a_node_reports_but_the_graph_does_not_show_yet_is_waited_for():
    # Just after joining, this process may have the fitter's report but not yet its subscription on
    # gait/cycle in its graph: the keyframes node's cycle writer then seems to have 1 reader to match, and
    # the fitter's subscription 0 writers, both "matched" although the fitter may not hear gait/cycle yet.
    endpoints = [e for e in _chain() if not (e.node_name == 'gait_fitter' and e.topic == '/gait/cycle')]
    graph = Graph(endpoints)
    watch = ChainWatch(graph)
    for name, pairs in MATCHED.items():
        graph.callback(_diag(name, {**pairs, 'matched_subscribers:/gait/cycle': 1} if name == 'gait_keyframes'
                                else {**pairs, 'matched_publishers:/gait/cycle': 0} if name == 'gait_fitter' else pairs))
    assert watch.unmatched(chain_topics()) == ['gait_fitter: its subscription on /gait/cycle is not in the graph yet']
