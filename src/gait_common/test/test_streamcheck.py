from gait_common.streamcheck import CLOCK_JUMP, DUPLICATE, OK, OUT_OF_ORDER, StampCheck, StampCheckConfig

S = 1_000_000_000


def test_classification():
    c = StampCheck(StampCheckConfig(clock_jump_ns=S))
    assert c.check(10 * S) == OK
    assert c.check(10 * S) == DUPLICATE
    assert c.check(10 * S - S // 10) == OUT_OF_ORDER
    assert c.last_ns == 10 * S  # a skipped frame does not move the reference
    assert c.check(11 * S) == OK
    assert c.check(2 * S) == CLOCK_JUMP
    assert c.resets == 1
    assert c.check(2 * S + 1) == OK
