import pytest

from teleop.config import from_dict
from teleop.env import EnvConfig
from teleop.errors import InvalidConfig
from teleop.ik import IKConfig
from teleop.tactile import TactileConfig


def test_unknown_config_keys_raise_with_the_valid_ones():
    with pytest.raises(InvalidConfig, match=r"Unknown key\(s\) \['heigth'\] for TactileConfig. Valid keys: .*height"):
        from_dict(TactileConfig, {"heigth": 100})
    assert from_dict(TactileConfig, {"height": 60, "width": 80}).width == 80


@pytest.mark.parametrize(
    ("factory", "fragment"),
    [
        (lambda: TactileConfig(height=4), "at least 8x8"),
        (lambda: TactileConfig(fov_along_deg=(30.0, 10.0)), "fov_along_deg"),
        (lambda: TactileConfig(stiffness=0), "stiffness must be > 0"),
        (lambda: IKConfig(workspace_low=(1, 1, 1)), "must be below workspace_high"),
        (lambda: EnvConfig(sim_dt=0.1), "0 < sim_dt <= ctrl_dt"),
    ],
)
def test_invalid_values_are_refused_at_construction(factory, fragment):
    with pytest.raises(InvalidConfig, match=None) as info:
        factory()
    assert fragment in str(info.value)


def test_changed_flags_reproduce_a_config_through_its_cli():
    import argparse

    from vtdata.cli import study
    from vtdata.cli.fields import changed_flags, from_args
    from vtdata.eval.study_config import StudyConfig

    cfg = StudyConfig(out="s", tasks=["push", "wipe_cloth"], trials=3, failure_rate=0.5, objective="pixels")
    flags = changed_flags(cfg, skip=("out",))
    assert flags[:2] == ["--tasks", "push"] and "--episodes" not in flags  # defaults left out
    parser = argparse.ArgumentParser()
    study.add_arguments(parser)
    assert from_args(StudyConfig, parser.parse_args(["--out", "s", *flags])) == cfg


def test_a_sensor_recorded_before_the_dome_reads_back_as_the_pad_it_was():
    from teleop.config import to_dict

    old = {
        k: v
        for k, v in to_dict(TactileConfig()).items()
        if k not in ("projection", "dome_fov_deg", "elastomer", "gel_modulus")
    }
    cfg = from_dict(TactileConfig, old)
    assert (cfg.projection, cfg.elastomer) == ("pad", "linear")
    assert from_dict(TactileConfig, {"height": 60}).projection == "dome"  # a partial config takes today's defaults
    assert from_dict(TactileConfig, to_dict(TactileConfig())) == TactileConfig()
    with pytest.raises(InvalidConfig, match="projection must be one of dome, pad"):
        TactileConfig(projection="fisheye")
