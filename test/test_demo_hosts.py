"""`make demo-hosts`: the chain with every node, the player and the recorder in its own network namespace."""

import re
import subprocess
import sys

import pytest

from gait_bringup.demo_hosts import ROLES, unsupported_reason


def test_the_chain_across_five_network_namespaces_gives_the_one_host_joint_states(default_bag, tmp_path):
    reason = unsupported_reason()
    if reason:
        pytest.skip(f'network namespaces cannot be made here: {reason}')
    out = tmp_path / 'outputs'
    # no shedding: the comparison with `process --online` then holds however loaded the machine is
    r = subprocess.run([sys.executable, '-m', 'gait_bringup.demo_hosts', '--bag', str(default_bag), '-o', str(out),
                        '--no-shed'], capture_output=True, text=True, timeout=300, check=False)
    text = r.stdout + r.stderr
    assert r.returncode == 0, text
    assert 'the same stamps and angles on all 80 frames compared' in text, text
    sent = {m[0]: float(m[1]) for m in re.findall(r'demo-hosts: (\w+)\s+sent\s+([\d.]+) MB', text)}
    assert set(sent) == set(ROLES), text
    # the images and masks left the player's namespace over its link, not through shared memory
    assert sent['player'] > 10.0 and sent['tracker'] > 0.1 and sent['fitter'] > 0.1, text
    addresses = re.findall(r'demo-hosts: (\w+)\s+at (10\.77\.0\.\d+)', text)
    assert len({a for _, a in addresses}) == len(ROLES), text


def test_an_output_that_is_not_a_bag_is_refused_and_kept(tmp_path, capsys):
    from gait_bringup.demo_hosts import main

    keep = tmp_path / 'notes'
    keep.mkdir()
    (keep / 'a.txt').write_text('mine')
    assert main(['-o', str(keep)]) == 2
    assert (keep / 'a.txt').read_text() == 'mine'
    assert 'is not a rosbag2 directory' in capsys.readouterr().err
