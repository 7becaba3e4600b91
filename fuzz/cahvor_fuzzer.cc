// libFuzzer target for the CAHV / CAHVOR / CAHVORE camera model
// (camera/cahvor.h): the validating constructor, projection, back-projection
// and linearisation. A degenerate model must be refused with traverse::Error;
// a model that is accepted must give finite pixels, rays, Jacobians and a
// finite linearisation for reasonable points and pixels. Anything else (a
// crash, NaN or infinity out of an accepted model, undefined behaviour,
// another exception type) is a bug.
//
// The input, read from the front (missing bytes read as 0):
//   byte 0          model type (mod 3: CAHV, CAHVOR, CAHVORE)
//   bytes 1-4       width, height: each a little-endian int16 added to 1024
//   22 values       C, A, H, V, O, R, E (3 each) and the linearity
//   then            test points (3 values each) and pixels (2 values each)
// Each value is one selector byte s and what it needs:
//   s % 4 == 0      a raw little-endian double (8 more bytes)
//   s % 4 == 1      the base value: the MSL Navcam CAHVOR model, E = 0, linearity 1
//   s % 4 == 2      the base value scaled by 1 + b / 128 · 10^-((s >> 2) & 7) for one more byte b (int8)
//   s % 4 == 3      a special value, kSpecial[(s >> 2) % size]
// For test points the base is a point 1 to 100 m in front of the camera, for
// pixels one inside the image.
//
//   cahvor_fuzzer -max_len=1024 corpus_work/ fuzz/corpus/cahvor_fuzzer/
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <optional>
#include <sstream>
#include <string>

#include <Eigen/Core>

#include "traverse/camera/cahvor.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"

namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kSpecial[] = {0.0,    -0.0,   1.0,   -1.0,   kInf,     -kInf,   std::numeric_limits<double>::quiet_NaN(),
                               1e308,  -1e308, 5e-324, 1e-300, 1e154,    -1e154,  std::numeric_limits<double>::max(),
                               0.5,    2.0,    1e-3,   -1e-3,  1e6,      -1e6,    1.0 - 1e-3,
                               1.0 + 1e-3, -0.999, 1e-8,  -1e-8, 0.785398, 1.5708, 3.14159};

// Reads the input from the front; past its end every byte is 0.
class Reader {
 public:
  Reader(const uint8_t* data, size_t size) : data_(data), size_(size) {}

  uint8_t Byte() { return pos_ < size_ ? data_[pos_++] : 0; }
  bool Empty() const { return pos_ >= size_; }

  double Raw() {
    uint8_t bytes[8] = {};
    for (uint8_t& b : bytes) b = Byte();
    uint64_t bits = 0;
    for (int i = 7; i >= 0; --i) bits = (bits << 8) | bytes[i];
    double d;
    std::memcpy(&d, &bits, sizeof d);
    return d;
  }

  // One value as described at the top, around `base`.
  double Value(double base) {
    const uint8_t s = Byte();
    switch (s % 4) {
      case 0:
        return Raw();
      case 1:
        return base;
      case 2: {
        const auto b = static_cast<int8_t>(Byte());
        return base * (1.0 + b / 128.0 * std::pow(10.0, -((s >> 2) & 7)));
      }
      default:
        return kSpecial[(s >> 2) % (sizeof kSpecial / sizeof kSpecial[0])];
    }
  }

  Vector3d Vector(const Vector3d& base) {
    const double x = Value(base.x());
    const double y = Value(base.y());
    const double z = Value(base.z());
    return Vector3d(x, y, z);
  }

 private:
  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 0;
};

// The MSL Navcam left camera of the real product in ../shared/data/msl_navcam.
traverse::CahvorParams BaseParams() {
  traverse::CahvorParams p;
  p.c = {1.01824, 0.66285, -1.84556};
  p.a = {-0.00209933, 0.687818, 0.725869};
  p.h = {-1225.78, 346.188, 366.946};
  p.v = {0.102318, -543.602, 1207.06};
  p.o = {-0.00209686, 0.687818, 0.725869};
  p.r = {0.0, 0.000118317, 0.0063923};
  p.e = {0.0, 0.0, 0.0};
  p.linearity = 1.0;
  return p;
}

// The model, for check failures.
std::string Describe(const traverse::CahvorCamera& cam) {
  const traverse::CahvorParams& p = cam.params();
  std::ostringstream out;
  out.precision(17);
  const auto v = [&out](const char* name, const Vector3d& x) { out << " " << name << " = (" << x.x() << ", " << x.y() << ", " << x.z() << ")"; };
  out << "model " << static_cast<int>(p.type) << " (0 CAHV, 1 CAHVOR, 2 CAHVORE) " << cam.width() << "x" << cam.height();
  v("C", p.c);
  v("A", p.a);
  v("H", p.h);
  v("V", p.v);
  v("O", p.o);
  v("R", p.r);
  v("E", p.e);
  out << " linearity = " << p.linearity;
  return out.str();
}

constexpr double kCos89 = 0.017452406437283512;

// True if `point` - `c` is `d` to 1e-9 relative: test points far from a
// distant C lose their offset to rounding, which is the test's fault, not
// the model's.
bool Representable(const Vector3d& point, const Vector3d& c, const Vector3d& d) {
  return ((point - c) - d).norm() <= 1e-9 * d.norm() && d.norm() > 0.0;
}

bool Finite(const traverse::CameraRay& ray) { return ray.origin.allFinite() && ray.direction.allFinite(); }

void Exercise(const traverse::CahvorCamera& cam, Reader& in) {
  const double w = cam.width();
  const double h = cam.height();
  const traverse::CahvorParams& p = cam.params();

  // Back-projection of the corners, the centre and the pixels of the input.
  const Vector2d fixed[] = {{-0.5, -0.5}, {w - 0.5, -0.5}, {-0.5, h - 0.5}, {w - 0.5, h - 0.5}, {0.5 * w, 0.5 * h}};
  int checked = 0;
  const auto unproject = [&](const Vector2d& px) {
    const traverse::CameraRay ray = cam.Unproject(px);
    TRV_CHECK(Finite(ray)) << "accepted " << Describe(cam) << ", pixel (" << px.transpose() << "): ray origin "
                           << ray.origin.transpose() << ", direction " << ray.direction.transpose();
    TRV_CHECK(std::abs(ray.direction.norm() - 1.0) < 1e-6)
        << "accepted " << Describe(cam) << ", pixel (" << px.transpose() << "): ray direction of norm "
        << ray.direction.norm();
    // A point on the ray projects (if it does) to a finite pixel.
    for (const double distance : {1.0, 10.0}) {
      const Vector3d point = ray.PointAt(distance);
      if (!Representable(point, p.c, (ray.origin - p.c) + distance * ray.direction)) continue;
      traverse::Matrix2x3d jacobian;
      const std::optional<Vector2d> back = cam.Project(point, &jacobian);
      if (back) {
        TRV_CHECK(back->allFinite() && jacobian.allFinite())
            << "accepted " << Describe(cam) << ", point " << distance << " m along the ray of pixel ("
            << px.transpose() << "): pixel " << back->transpose() << ", Jacobian " << jacobian.row(0) << "; "
            << jacobian.row(1);
      }
    }
    ++checked;
  };
  for (const Vector2d& px : fixed) unproject(px);
  while (!in.Empty() && checked < 16) {
    const uint8_t kind = in.Byte();
    if (kind % 2 == 0) {
      const double x = in.Value(0.5 * w);
      const double y = in.Value(0.5 * h);
      // Pixels within one image size of the image.
      if (std::isfinite(x) && std::isfinite(y) && std::abs(x - 0.5 * w) <= 1.5 * w && std::abs(y - 0.5 * h) <= 1.5 * h) {
        unproject(Vector2d(x, y));
      }
    } else {
      // Points 1 mm to 1000 km from C, less than 89° off A.
      const Vector3d d = in.Vector(10.0 * p.a);
      const double distance = d.norm();
      if (!(distance >= 1e-3 && distance <= 1e6) || !(d.dot(p.a.normalized()) > kCos89 * distance)) continue;
      const Vector3d point = p.c + d;
      if (!Representable(point, p.c, d)) continue;
      traverse::Matrix2x3d jacobian;
      const std::optional<Vector2d> px = cam.Project(point, &jacobian);
      if (px) {
        TRV_CHECK(px->allFinite() && jacobian.allFinite())
            << "accepted " << Describe(cam) << ", point C + (" << d.transpose() << "): pixel " << px->transpose()
            << ", Jacobian " << jacobian.row(0) << "; " << jacobian.row(1);
        (void)cam.InImage(*px);
      }
      ++checked;
    }
  }

  const traverse::CahvLinearization lin = cam.Linearize();
  TRV_CHECK(std::isfinite(lin.hs) && lin.hs > 0.0 && std::isfinite(lin.vs) && lin.vs > 0.0 &&
            std::isfinite(lin.hc) && std::isfinite(lin.vc) && std::isfinite(lin.non_orthogonality) &&
            lin.reference_from_camera.rotation.coeffs().allFinite() &&
            lin.reference_from_camera.translation.allFinite())
      << "accepted " << Describe(cam) << ": linearised hs " << lin.hs << " hc " << lin.hc << " vs " << lin.vs
      << " vc " << lin.vc << " non-orthogonality " << lin.non_orthogonality;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Reader in(data, size);
  traverse::CahvorParams p = BaseParams();
  switch (in.Byte() % 3) {
    case 0:
      p.type = traverse::CahvorType::kCahv;
      break;
    case 1:
      p.type = traverse::CahvorType::kCahvor;
      break;
    default:
      p.type = traverse::CahvorType::kCahvore;
      break;
  }
  const auto size16 = [&in] {
    const uint8_t lo = in.Byte();
    const uint8_t hi = in.Byte();
    return 1024 + static_cast<int16_t>(static_cast<uint16_t>(lo | (hi << 8)));
  };
  const int width = size16();
  const int height = size16();
  p.c = in.Vector(p.c);
  p.a = in.Vector(p.a);
  p.h = in.Vector(p.h);
  p.v = in.Vector(p.v);
  p.o = in.Vector(p.o);
  p.r = in.Vector(p.r);
  p.e = in.Vector(p.e);
  p.linearity = in.Value(p.linearity);

  std::optional<traverse::CahvorCamera> cam;
  try {
    cam.emplace(p, width, height, "fuzz");
  } catch (const traverse::Error&) {
    return 0;  // a degenerate model: the expected refusal
  }
  Exercise(*cam, in);
  return 0;
}
