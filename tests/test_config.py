"""The pipeline YAML: defaults, overrides, and errors that name the field."""

import pytest

from stairloc.inference.common.errors import ConfigError
from stairloc.inference.config import PipelineConfig, load_config


def test_packaged_default_equals_the_code_defaults():
    assert load_config() == PipelineConfig()


def test_partial_file_overrides_only_its_fields(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("parallel:\n  method: angle\ngeometry:\n  rise_range_m: [0.1, 0.22]\n")
    cfg = load_config(p)
    assert cfg.parallel.method == "angle" and cfg.parallel.tolerance_deg == 3.0
    assert cfg.geometry.rise_range_m == (0.1, 0.22)


@pytest.mark.parametrize("text,field", [
    ("geometry:\n  min_nosing: 3\n", "geometry.min_nosing: unknown field"),
    ("geometry:\n  min_nosings: three\n", "geometry.min_nosings: expected an integer like 3"),
    ("geometry:\n  min_nosings: 0\n", "geometry.min_nosings: expected a positive number"),
    ("depth:\n  max_range_m: -2\n", "depth.max_range_m: expected a positive number"),
    ("geometry:\n  run_range_m: [0.4, 0.2]\n", "geometry.run_range_m: expected 0 < low < high"),
    ("parallel:\n  method: hough\n", "parallel.method: expected one of angle, vanishing_point"),
    ("lines: 3\n", "lines: expected a mapping"),
    ("depth:\n  max_range_m: .nan\n", "depth.max_range_m"),
    # Limits declared on the fields.
    ("gravity:\n  inlier_deg: 50\n", "gravity.inlier_deg: expected a finite number > 0 and <= 45"),
    ("detector:\n  conf_threshold: 1.5\n",
     "detector.conf_threshold: expected a fraction in [0, 1]"),
    ("brink:\n  min_columns: 0\n", "brink.min_columns: expected a fraction in (0, 1]"),
    ("rise:\n  min_columns: -1\n", "rise.min_columns: expected a positive number"),
    ("rise:\n  min_riser_share: -0.5\n", "rise.min_riser_share: expected a non-neg"),
    ("lines:\n  depth_edges:\n    mode: sometimes\n",
     "lines.depth_edges.mode: expected one of never, fallback, always"),
    ("geometry:\n  rise_range_m: [0.1, -0.2]\n", "geometry.rise_range_m: expected a positive"),
    ("geometry:\n  complete_max_steps: -1\n", "geometry.complete_max_steps: expected a non-neg"),
    ("depth:\n  surface_band_px: [8, 4]\n", "depth.surface_band_px: expected [near, far] with"),
    ("depth:\n  surface_band_px: [1, 4]\n", "depth.surface_band_px: expected [near, far] with"),
    ("depth:\n  surface_band_px: [4]\n", "depth.surface_band_px: expected a list of 2"),
])
def test_bad_fields_are_named(tmp_path, text, field):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("(", r"\(")):
        load_config(p)


def test_a_moved_field_says_where_it_went(tmp_path):
    """One brink threshold: the proposal's old brink.drop_min_m names its replacement."""
    from stairloc.inference.common.errors import ConfigError
    from stairloc.inference.config import load_config

    path = tmp_path / "p.yaml"
    path.write_text("brink:\n  drop_min_m: 0.2\n")
    with pytest.raises(ConfigError, match=r"brink\.drop_min_m: now geometry\.brink_drop_min_m"):
        load_config(path)
    path.write_text("geometry:\n  brink_drop_min_m: 0.2\n")
    assert load_config(path).geometry.brink_drop_min_m == 0.2


def test_every_switch_of_the_pipeline_config_can_be_flipped_in_yaml(tmp_path):
    # A switch under a section whose numbers must be positive: false (0) is no number.
    import dataclasses

    import yaml

    from stairloc.inference.config import PipelineConfig, load_config

    def switches(obj, where=()):
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                yield from switches(value, (*where, f.name))
            elif isinstance(value, bool):
                yield (*where, f.name), value

    found = list(switches(PipelineConfig()))
    assert len(found) >= 7
    doc: dict = {}
    for path, value in found:
        node = doc
        for key in path[:-1]:
            node = node.setdefault(key, {})
        node[path[-1]] = not value
    (tmp_path / "flipped.yaml").write_text(yaml.safe_dump(doc))
    cfg = load_config(tmp_path / "flipped.yaml")
    for path, value in found:
        node = cfg
        for key in path:
            node = getattr(node, key)
        assert node is (not value), ".".join(path)
