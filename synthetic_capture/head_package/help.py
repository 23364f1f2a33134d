"""The head.toml format in a few lines, for ``--help`` (no imports: the CLI loads it at start)."""

HEAD_TOML_HELP = """\
A head package is a folder with a head.toml (paths relative to it):
  units = "mm"                  mm | cm | m | in (checked: a head spans 100-1000 mm)
  neutral = "neutral.obj"       OBJ or PLY with UVs in [0, 1]
  [blendshapes] NAME = "b.obj"  same topology as the neutral
  [expressions] NAME = "e.obj"  a full mesh, or NAME = { BLENDSHAPE = weight, ... }
                                (neutral + sum of w (B - neutral)); [held_out] likewise
  [landmarks] ID = vertex | [u, v]   standard marker ids; at least eye_outer_l/_r,
                                eye_inner_l/_r, nose_tip, mouth_corner_l/_r, chin
  optional: align = "landmarks" | "transform" | "none"; [transform] rotation_deg,
  translation_mm; uv_layout = "own" | "harness"; identity_seed; texture_size;
  albedo = "albedo.png"; [displacement] EXPRESSION|BLENDSHAPE = "h.exr" (mm);
  [markers] ID = vertex | [u, v]; [drives] SHAPE = { CONTROL = weight };
  [identities] NAME = "other_neutral.obj" (two or more: the generic head is their mean)
See the README, "Bringing your own head (head packages)"."""
