"""ChainWatch: the stage nodes' matched counts (from /diagnostics) against the graph."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from gait_bringup.readiness import CHAIN_NODES, ChainWatch, chain_topics


class Graph:
    """A node as ChainWatch uses it: one subscription, and the graph's endpoint counts."""

    def __init__(self, subscribers: dict[str, int], publishers: dict[str, int]) -> None:
        self.subscribers, self.publishers = subscribers, publishers
        self.callback = None

    def create_subscription(self, _type, topic, callback, _qos):
        assert topic == '/diagnostics'
        self.callback = callback
        return object()

    def count_subscribers(self, topic: str) -> int:
        return self.subscribers.get(topic, 0)

    def count_publishers(self, topic: str) -> int:
        return self.publishers.get(topic, 0)


def _kv(key: str, value: int) -> KeyValue:
    return KeyValue(key=key, value=str(value))


def _diag(name: str, pairs: dict[str, int]) -> DiagnosticArray:
    return DiagnosticArray(status=[DiagnosticStatus(name=name, values=[_kv('shed', 0)]
                                                    + [_kv(k, v) for k, v in pairs.items()])])


GRAPH_SUBSCRIBERS = {'/gait/tracks': 2, '/gait/cycle': 2, '/gait/status': 1, '/camera/mask': 3}
GRAPH_PUBLISHERS = {'/camera/mask': 1, '/gait/tracks': 1, '/gait/cycle': 1}
MATCHED = {
    'gait_tracker': {'matched_subscribers:/gait/tracks': 2, 'matched_publishers:/camera/mask': 1},
    'gait_keyframes': {'matched_publishers:/gait/tracks': 1, 'matched_subscribers:/gait/cycle': 2,
                       'matched_publishers:/camera/mask': 1},
    'gait_fitter': {'matched_publishers:/gait/cycle': 1, 'matched_subscribers:/gait/status': 1,
                    'matched_publishers:/camera/mask': 1, 'matched_subscribers:/gait/body_markers': 0},
}


def test_ready_only_when_every_node_reported_every_link_matched():
    graph = Graph(GRAPH_SUBSCRIBERS, GRAPH_PUBLISHERS)
    watch = ChainWatch(graph)
    assert watch.unmatched(chain_topics()) == [f'{n}: no /diagnostics received yet' for n in CHAIN_NODES]
    graph.callback(_diag('gait_tracker', MATCHED['gait_tracker']))
    graph.callback(_diag('gait_fitter', MATCHED['gait_fitter']))
    assert watch.unmatched(chain_topics()) == ['gait_keyframes: no /diagnostics received yet']
    # The keyframes node lists both readers of gait/cycle in the graph but has matched one.
    graph.callback(_diag('gait_keyframes', {**MATCHED['gait_keyframes'], 'matched_subscribers:/gait/cycle': 1}))
    assert watch.unmatched(chain_topics()) == ['gait_keyframes: /gait/cycle matched to 1 of the 2 readers in the graph']
    # Only the topics asked about count.
    assert watch.unmatched(['/gait/tracks', '/camera/mask']) == []
    # The latest report replaces the earlier one.
    graph.callback(_diag('gait_keyframes', MATCHED['gait_keyframes']))
    assert watch.unmatched(chain_topics()) == []


def test_a_writer_not_yet_matched_by_a_subscription_is_reported():
    graph = Graph(GRAPH_SUBSCRIBERS, GRAPH_PUBLISHERS)
    watch = ChainWatch(graph)
    for name, pairs in MATCHED.items():
        graph.callback(_diag(name, pairs))
    graph.callback(_diag('gait_fitter', {**MATCHED['gait_fitter'], 'matched_publishers:/camera/mask': 0}))
    assert watch.unmatched(chain_topics()) == ['gait_fitter: /camera/mask matched to 0 of the 1 writers in the graph']
    # A report from a node not in the chain is ignored.
    graph.callback(_diag('someone_else', {'matched_subscribers:/gait/status': 0}))
    assert watch.unmatched(chain_topics()) == ['gait_fitter: /camera/mask matched to 0 of the 1 writers in the graph']
