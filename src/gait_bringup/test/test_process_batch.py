"""`process` over several bags or a folder of bags: one child process per bag, --jobs at a time, failures isolated."""

import shutil
from pathlib import Path

import pytest

from gait_bringup.bagio import BagError, read_raw
from gait_bringup.batch import expand_inputs, is_bag, output_name

ROOT = Path(__file__).resolve().parents[3]
DEFAULT_BAG = ROOT / 'bags' / 'default'


def _bag_dir(path: Path) -> Path:
    """A stand-in rosbag2 directory (metadata.yaml and one .mcap); enough for the input expansion."""
    path.mkdir(parents=True)
    (path / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    (path / f'{path.name}.mcap').write_bytes(b'')
    return path


def test_a_folder_expands_to_its_bag_directories_and_mcap_files(tmp_path):
    a = _bag_dir(tmp_path / 'in' / 'a')
    b = _bag_dir(tmp_path / 'in' / 'b')
    c = tmp_path / 'in' / 'c.mcap'
    c.write_bytes(b'')
    (tmp_path / 'in' / 'notes.txt').write_text('not a bag')
    (tmp_path / 'in' / 'empty').mkdir()
    assert is_bag(a) and is_bag(c) and not is_bag(tmp_path / 'in')
    assert expand_inputs([tmp_path / 'in']) == [a, b, c]
    assert expand_inputs([b, tmp_path / 'in' / 'c.mcap']) == [b, c]
    assert [output_name(p) for p in (a, c)] == ['a', 'c']


def test_inputs_that_name_no_bag_or_clash_are_refused(tmp_path):
    with pytest.raises(BagError, match='does not exist'):
        expand_inputs([tmp_path / 'missing'])
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='holds no bags'):
        expand_inputs([tmp_path / 'empty'])
    a = _bag_dir(tmp_path / 'x' / 'walk')
    (tmp_path / 'y').mkdir()
    (tmp_path / 'y' / 'walk.mcap').write_bytes(b'')
    with pytest.raises(BagError, match='both write walk'):
        expand_inputs([a, tmp_path / 'y' / 'walk.mcap'])


@pytest.fixture(scope='module')
def batch(tmp_path_factory):
    if not DEFAULT_BAG.exists():
        pytest.fail(f'{DEFAULT_BAG} is missing: regenerate it with `make bag`')
    from gait_bringup.process import main

    d = tmp_path_factory.mktemp('batch')
    folder = d / 'in'
    folder.mkdir()
    shutil.copytree(DEFAULT_BAG, folder / 'one')
    shutil.copytree(DEFAULT_BAG, folder / 'two')
    # a damaged bag between the good ones: the first 4 kB of the real file
    (folder / 'broken.mcap').write_bytes(next(DEFAULT_BAG.glob('*.mcap')).read_bytes()[:4096])
    single = d / 'single'
    assert main([str(DEFAULT_BAG), '-o', str(single), '--no-progress']) == 0
    rc = main([str(folder), '-o', str(d / 'out'), '--jobs', '2', '--no-progress'])
    return rc, d / 'out', single


def test_jobs_2_on_a_folder_gives_the_outputs_of_single_runs(batch):
    rc, out, single = batch
    ref = list(read_raw(single))
    assert len(ref) > 100
    for name in ('one', 'two'):
        assert list(read_raw(out / name)) == ref, f'{name}: the batch output differs from a single run'
        assert (out / f'{name}.log').read_text().count('frames in:') == 1


def test_a_bad_bag_fails_alone_and_is_reported(batch):
    rc, out, _ = batch
    assert rc == 1  # one bag failed, the others were processed
    log = (out / 'broken.log').read_text()
    assert 'truncated or corrupted' in log
    assert (out / 'one').is_dir() and (out / 'two').is_dir()


def test_the_summary_names_each_bag_and_the_failure(tmp_path, capsys):
    from gait_bringup.process import main

    folder = tmp_path / 'in'
    folder.mkdir()
    (folder / 'junk.mcap').write_bytes(b'not an mcap file at all')
    (folder / 'also_junk.mcap').write_bytes(b'')
    assert main([str(folder), '-o', str(tmp_path / 'out'), '-j', '2', '--no-progress']) == 1
    text = capsys.readouterr().out
    assert text.count('FAILED') == 2 and 'junk.mcap' in text and 'also_junk.mcap' in text
    assert '0 of 2 bags processed, 2 failed' in text


def test_bad_jobs_and_a_file_as_the_output_folder_are_refused(tmp_path, capsys):
    from gait_bringup.process import main

    assert main([str(DEFAULT_BAG), '-o', str(tmp_path / 'o'), '--jobs', '0']) == 2
    f = tmp_path / 'file'
    f.write_text('')
    assert main([str(DEFAULT_BAG), str(DEFAULT_BAG), '-o', str(f)]) == 2
    assert 'must be a folder' in capsys.readouterr().err
