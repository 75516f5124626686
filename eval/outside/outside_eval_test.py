#!/usr/bin/python3
"""A scene from outside (outside_eval.py) through the real topomapd.

Rocks in coastal water, a 40-60 m loop flown three times at 20% steps of
the footprint, the altitude swelling 5%, CreateMap with the camera model
only. The bounds are the issue's: the service below the plain chain on
every pass, at least 98% of the revisits localised, no Localize answer
OK and more than 0.5 m off.

  outside_eval_test.py TOPOMAPD
"""
import os
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import outside_eval  # noqa: E402

TOPOMAPD = None


class OutsideSceneTest(unittest.TestCase):

    def test_rocks_in_coastal_water(self):
        with tempfile.TemporaryDirectory() as d:
            s = outside_eval.run_scene(d, "rocks", "coastal", "loop", 0.2, 6,
                                       1, 0.05, TOPOMAPD)
        print(outside_eval.table([("rocks_coastal_loop", s)]))
        self.assertEqual(len(s["service_error_m"]), 3)
        for p, (service, chain) in enumerate(
                zip(s["service_error_m"], s["reference_error_m"])):
            self.assertLess(service, chain, "pass %d" % (p + 1))
        self.assertGreaterEqual(s["revisits_localized"], 0.98)
        self.assertGreaterEqual(s["localize_ok"], 20)
        self.assertEqual(s["localize_ok_over_half_metre"], 0)


if __name__ == "__main__":
    TOPOMAPD = sys.argv.pop(1)
    unittest.main()
