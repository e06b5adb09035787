"""Judge the shipped detection confidence on shift-suite seeds, without refitting it.

For every seed, TS²P runs on the rendered scan; each accepted main opening gives its confidence and
whether it is right by the labelled-scene rule (``bench.dataset.score_scene``: coverage of the main gap
>= 0.75 and little outside every gap; any opening on a wall without a gap is wrong). Prints the expected
calibration error (10 equal bins, weighted by count) with its bootstrap interval and the noise floor of a
perfectly calibrated model (:func:`gapflyt.perception.confidence.calibration_error_spread`), the mean
confidence and the accuracy, and writes the rows. ``benchmarks/calibrate_confidence.py`` refits the
model; this only checks it after a detector change.

Usage::

    python benchmarks/confidence_ece_check.py 1000 1450 rows.json
"""
import json
import sys
from multiprocessing import Pool

import numpy as np


def one(seed: int):
    """(seed, confidence of the main opening, right?) or None when nothing was found."""
    from gapflyt.bench.dataset import score_scene
    from gapflyt.bench.shift import shift_labelled_scene
    from gapflyt.perception.detect import detect_gap
    from gapflyt.sim.shift import render_shift_scan
    s = render_shift_scan(seed)
    det = detect_gap(s.reference, s.others, max_workers=1)
    if not det.found:
        return None
    row = score_scene(shift_labelled_scene(s), det.opening, 0).row()
    return (seed, float(det.openings[0].confidence), bool(row['passed']))


if __name__ == '__main__':
    from gapflyt.perception.confidence import calibration_error_spread

    seeds = range(int(sys.argv[1]), int(sys.argv[2]))
    with Pool(2) as p:
        out = [r for r in p.map(one, seeds) if r is not None]
    conf = np.array([c for _, c, _ in out])
    ok = np.array([k for _, _, k in out], bool)
    spread = calibration_error_spread(conf, ok)
    print(json.dumps({'seeds': [seeds.start, seeds.stop - 1], 'mean_conf': float(conf.mean()),
                      'accuracy': float(ok.mean()), **spread}))
    json.dump({'seeds': [seeds.start, seeds.stop - 1], 'rows': out, **spread}, open(sys.argv[3], 'w'))
