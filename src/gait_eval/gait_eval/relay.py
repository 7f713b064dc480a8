"""Do-nothing stand-ins for the three gait nodes: the transport-only baseline of the live benchmark.

``python -m gait_eval.relay ROLE [--mode chain|image]`` starts one relay node. Three of them (roles
``tracker``, ``keyframes``, ``fitter``) have the chain's topology and QoS but do no work: they take the
raw CDR bytes (``raw=True``: no deserialisation) and publish a pre-serialised message whose header stamp
is patched to the input's, so the measured rate and latency are those of DDS plus rclpy alone.

- ``--mode chain`` (default): the same subscriptions and message types as the real nodes. tracker:
  ``camera/image_raw`` + ``camera/mask`` -> ``gait/tracks``; keyframes: ``gait/tracks`` + mask ->
  ``gait/cycle``; fitter: ``gait/cycle`` + mask -> ``gait/joint_states`` + ``gait/status``.
- ``--mode image``: every hop forwards the whole image (``relay/image_1``, ``relay/image_2``), so each
  of the three processes receives and sends every image.

QoS: inputs as the nodes with ``input_qos:=reliable`` (``QOS_INPUT_KEEP_ALL``: reliable, keep all, volatile),
outputs as their derived streams (``QOS_STREAM``: reliable, keep all, volatile).
"""

from __future__ import annotations

import argparse
import sys

from gait_common import names

ROLES = ('tracker', 'keyframes', 'fitter')
MODES = ('chain', 'image')
TOPIC_HOP_1 = 'relay/image_1'
TOPIC_HOP_2 = 'relay/image_2'


def patch_stamp(template: bytes, raw: bytes) -> bytes:
    """``template`` with its header stamp (CDR bytes 4..12: sec, nanosec) replaced by ``raw``'s.

    Both are CDR-serialised messages that start with a ``std_msgs/Header`` and the same encapsulation.
    """
    return template[:4] + raw[4:12] + template[12:]


def _wiring(role: str, mode: str):
    """(trigger topic, trigger type, [(output topic, output type)])."""
    from sensor_msgs.msg import Image, JointState

    from gait_msgs.msg import FrameStatus, GaitCycle, Tracks

    fitter_out = [(names.TOPIC_JOINT_STATES, JointState), (names.TOPIC_STATUS, FrameStatus)]
    if mode == 'chain':
        return {'tracker': (names.TOPIC_IMAGE, Image, [(names.TOPIC_TRACKS, Tracks)]),
                'keyframes': (names.TOPIC_TRACKS, Tracks, [(names.TOPIC_CYCLE, GaitCycle)]),
                'fitter': (names.TOPIC_CYCLE, GaitCycle, fitter_out)}[role]
    return {'tracker': (names.TOPIC_IMAGE, Image, [(TOPIC_HOP_1, Image)]),
            'keyframes': (TOPIC_HOP_1, Image, [(TOPIC_HOP_2, Image)]),
            'fitter': (TOPIC_HOP_2, Image, fitter_out)}[role]


def _template(msg_type) -> bytes | None:
    """A serialised default message of ``msg_type`` (None: forward the input bytes unchanged)."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Image, JointState

    from gait_msgs.msg import FrameStatus

    if msg_type is Image:
        return None
    m = msg_type()
    m.header.frame_id = names.GROUND_FRAME if msg_type is JointState else 'camera'
    if msg_type is JointState:
        m.name = list(names.JOINT_NAMES)
        m.position = [0.0] * len(names.JOINT_NAMES)
    if msg_type is FrameStatus:
        m.outcome = FrameStatus.OUTCOME_FITTED
        m.reason = 'none'
        m.timing = 'relay'
    return serialize_message(m)


def make_node(role: str, mode: str = 'chain'):
    """The relay node of ``role`` (call after ``rclpy.init``)."""
    from rclpy.node import Node
    from sensor_msgs.msg import Image

    from gait_common.node_util import QOS_INPUT_KEEP_ALL, QOS_STREAM

    if role not in ROLES:
        msg = f'role must be one of {ROLES}, got {role!r}'
        raise ValueError(msg)
    if mode not in MODES:
        msg = f'mode must be one of {MODES}, got {mode!r}'
        raise ValueError(msg)
    trigger, trigger_type, outputs = _wiring(role, mode)
    node = Node(f'gait_relay_{role}')
    pubs = [(node.create_publisher(t, topic, QOS_STREAM), _template(t)) for topic, t in outputs]
    def on_trigger(raw: bytes) -> None:
        for pub, template in pubs:
            pub.publish(raw if template is None else patch_stamp(template, raw))

    # A camera input is reliable like the nodes' with input_qos:=reliable; a derived stream is QOS_STREAM.
    in_qos = QOS_INPUT_KEEP_ALL if trigger == names.TOPIC_IMAGE else QOS_STREAM
    node.create_subscription(trigger_type, trigger, on_trigger, in_qos, raw=True)
    node.create_subscription(Image, names.TOPIC_MASK, lambda raw: None, QOS_INPUT_KEEP_ALL, raw=True)
    return node


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='relay', description=__doc__.split('\n\n')[0])
    ap.add_argument('role', choices=ROLES)
    ap.add_argument('--mode', choices=MODES, default='chain')
    args, ros_args = ap.parse_known_args(argv)
    from gait_common.node_util import run_node

    return run_node(lambda: make_node(args.role, args.mode), ['relay', *ros_args])


if __name__ == '__main__':
    sys.exit(main())
