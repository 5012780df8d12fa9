"""The paper-figure example runs and writes its two pictures."""

import importlib.util
from pathlib import Path

from PIL import Image

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "paper_figures.py"


def test_paper_figures_example_writes_both_pngs(tmp_path):
    spec = importlib.util.spec_from_file_location("paper_figures", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main([str(tmp_path / "figures"), "--seed", "1"])
    # six square panels: one strip for OU, one row per Hurst index for fBM
    for name, rows in (("ou.png", 1), ("fbm.png", len(module.FBM_HURSTS))):
        with Image.open(tmp_path / "figures" / name) as image:
            assert image.format == "PNG"
            width, height = image.size
        assert width * rows == 6 * height, (name, image.size)
