#ifndef TOPOMAP_EVAL_SCENE_WATER_CONDITIONS_H_
#define TOPOMAP_EVAL_SCENE_WATER_CONDITIONS_H_

#include <cstdint>
#include <opencv2/core.hpp>

namespace topomap::eval {

// What the water and the vehicle's own lamp do to a down-looking camera's
// view of the floor, after the image-formation model of Jaffe and
// McGlamery as it is usually simplified:
//
//   I_c(p) = J(p) L_c(p) t + B_c (1 - t) + n,   t = exp(-turbidity h)
//   L_c(p) = spot(p) exp(-a_c 2h) + ambient exp(-a_c depth)
//
// J is the floor's reflectance (the rendered grey frame), h the altitude
// (the lamp's light goes down and back up), a_c the absorption of channel c
// (red is lost first), t the transmission through the turbid water, B_c the
// backscatter veil, spot() the fall-off of a lamp beside the camera, and n
// sensor noise. Forward scattering blurs the direct signal. All values are
// per frame; none is known to the server, which sees only the JPEG.
struct WaterConditions {
  double noise_sigma = 2.0;     // sensor noise, grey levels (0..255)
  double blur_sigma_px = 0.0;   // forward scatter / focus, Gaussian, pixels
  double spot_strength = 0.0;   // 0 = even light, 1 = the corners go black
  double spot_wobble_px = 0.0;  // lamp's aim moves this much frame to frame
  double depth_m = 0.0;         // below the surface, for the ambient light
  double ambient = 0.0;         // share of light from the surface, [0, 1]
  double turbidity = 0.0;       // attenuation by particles, per metre
  double backscatter = 0.0;     // veil brightness, grey levels
  // Altitude flown: nominal * (1 + altitude_variation * sin(...)), and the
  // altimeter's reading of it is off by altimeter_sigma (a fraction).
  double altitude_variation = 0.0;
  double altimeter_sigma = 0.0;

  // Graded levels used by the evaluation: 0 clear water and an even light,
  // 1 coastal, 2 harbour, 3 murky, 4 very murky with a strong hot spot.
  // Levels outside [0, 4] are clamped.
  static WaterConditions Level(int level);
};

// The colour frame (CV_8UC3, BGR) the camera delivers when it looks at
// `floor` (CV_8UC1, the ideal reflectance) from `altitude_m` in `water`.
// `frame_index` moves the lamp's hot spot and seeds the noise, so the same
// call gives the same image.
cv::Mat ApplyWater(const cv::Mat& floor, const WaterConditions& water,
                   double altitude_m, int64_t frame_index, uint64_t seed);

}  // namespace topomap::eval

#endif  // TOPOMAP_EVAL_SCENE_WATER_CONDITIONS_H_
