#include "traverse/odometry/motion_estimation.h"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>

#include "traverse/geometry/ransac.h"
#include "traverse/geometry/se3.h"
#include "traverse/util/check.h"
#include "traverse/util/error.h"
#include "traverse/util/options.h"

namespace traverse {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// A symmetric 3×3 matrix [[xx xy xz] [xy yy yz] [xz yz zz]].
struct Sym3 {
  double xx, xy, xz, yy, yz, zz;
  void Apply(const double v[3], double out[3]) const {
    out[0] = xx * v[0] + xy * v[1] + xz * v[2];
    out[1] = xy * v[0] + yy * v[1] + yz * v[2];
    out[2] = xz * v[0] + yz * v[1] + zz * v[2];
  }
};

// Inverse of a symmetric 3×3 matrix by cofactors; false unless it is
// positive definite by Sylvester's criterion. In closed form because it runs
// for every point of every RANSAC hypothesis and Gauss–Newton iteration,
// where a general 3×3 Cholesky dominated the step.
bool InverseSpd3(const Sym3& s, Sym3* inverse) {
  const double a = s.xx, b = s.xy, c = s.xz, d = s.yy, e = s.yz, f = s.zz;
  const double m00 = d * f - e * e, m01 = c * e - b * f, m02 = b * e - c * d;
  const double minor2 = a * d - b * b;
  const double det = a * m00 + b * m01 + c * m02;
  if (!(a > 0.0) || !(minor2 > 0.0) || !(det > 0.0) || !std::isfinite(det)) return false;
  const double k = 1.0 / det;
  if (!std::isfinite(k)) return false;  // det subnormal
  *inverse = {m00 * k, m01 * k, m02 * k, (a * f - c * c) * k, (b * c - a * e) * k, minor2 * k};
  return true;
}

// The same for an Eigen matrix (its upper triangle is read).
bool InverseSpd3(const Eigen::Matrix3d& s, Eigen::Matrix3d* inverse) {
  Sym3 w;
  if (!InverseSpd3(Sym3{s(0, 0), s(0, 1), s(0, 2), s(1, 1), s(1, 2), s(2, 2)}, &w)) return false;
  *inverse << w.xx, w.xy, w.xz, w.xy, w.yy, w.yz, w.xz, w.yz, w.zz;
  return true;
}

// eᵀ S⁻¹ e; +infinity if S is not positive definite.
double Mahalanobis2(const Eigen::Vector3d& e, const Eigen::Matrix3d& s) {
  Eigen::Matrix3d w;
  if (!InverseSpd3(s, &w)) return kInf;
  return e.dot(w * e);
}

// The per-point terms of the ML cost in plain scalars: they run for every
// point of every RANSAC hypothesis and Gauss–Newton iteration, and Eigen's
// fixed-size products, which an optimising build inlines, stay out-of-line
// calls under the sanitizers (most of the test suite's time). Same
// formulas as the Eigen forms, in another summation order.

// A rotation as row-major scalars.
struct Rotation9 {
  double m[9];
  explicit Rotation9(const Eigen::Matrix3d& r) {
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) m[3 * i + j] = r(i, j);
    }
  }
  // R p + t.
  void Transform(const Eigen::Vector3d& p, const Eigen::Vector3d& t, double out[3]) const {
    for (int i = 0; i < 3; ++i) out[i] = m[3 * i] * p.x() + m[3 * i + 1] * p.y() + m[3 * i + 2] * p.z() + t[i];
  }
  // R S Rᵀ of a symmetric S (all of S read).
  Sym3 Conjugate(const Eigen::Matrix3d& s) const {
    const double* c = s.data();  // column-major: c[3 j + k] = S(k, j)
    double rs[9];                // R S, row-major
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        rs[3 * i + j] = m[3 * i] * c[3 * j] + m[3 * i + 1] * c[3 * j + 1] + m[3 * i + 2] * c[3 * j + 2];
      }
    }
    const auto at = [&](int i, int j) {
      return rs[3 * i] * m[3 * j] + rs[3 * i + 1] * m[3 * j + 1] + rs[3 * i + 2] * m[3 * j + 2];
    };
    return {at(0, 0), at(0, 1), at(0, 2), at(1, 1), at(1, 2), at(2, 2)};
  }
};

// S₁ + S₂ from S₁'s upper triangle.
inline Sym3 Plus(const Eigen::Matrix3d& s1, const Sym3& s2) {
  const double* a = s1.data();
  return {a[0] + s2.xx, a[3] + s2.xy, a[6] + s2.xz, a[4] + s2.yy, a[7] + s2.yz, a[8] + s2.zz};
}


// εᵀ (Σ₁ + R Σ₂ Rᵀ)⁻¹ ε of one correspondence, ε = p₁ − (R p₂ + t); +infinity
// where the sum is not positive definite.
inline double PointCost(const Rotation9& r, const Eigen::Vector3d& t, const Eigen::Vector3d& p1,
                        const Eigen::Matrix3d& c1, const Eigen::Vector3d& p2, const Eigen::Matrix3d& c2) {
  double q[3];
  r.Transform(p2, t, q);
  const double e[3] = {p1.x() - q[0], p1.y() - q[1], p1.z() - q[2]};
  Sym3 w;
  if (!InverseSpd3(Plus(c1, r.Conjugate(c2)), &w)) return kInf;
  double we[3];
  w.Apply(e, we);
  return e[0] * we[0] + e[1] * we[1] + e[2] * we[2];
}

// Spread of a point set: sqrt of the two largest eigenvalues of its scatter
// matrix (largest first), about the mean.
std::pair<double, double> Spread(std::span<const Eigen::Vector3d> points) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& p : points) scatter += (p - mean) * (p - mean).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter, Eigen::EigenvaluesOnly);
  const Eigen::Vector3d l = eig.eigenvalues().cwiseMax(0.0);  // ascending
  return {std::sqrt(l(2)), std::sqrt(l(1))};
}

// Collinear or coincident, relative to the set's extent.
bool IsCollinear(std::span<const Eigen::Vector3d> points) {
  const auto [major, minor] = Spread(points);
  return !(major > 0.0) || minor <= 1e-7 * major;
}

// Samples too small or too thin to fix a rotation (RansacOptions).
bool SampleDegenerate(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                      double min_separation, double min_aspect) {
  const Eigen::Vector3d ab = b - a, ac = c - a, bc = c - b;
  const double l_ab = ab.squaredNorm(), l_ac = ac.squaredNorm(), l_bc = bc.squaredNorm();
  const double longest = std::max({l_ab, l_ac, l_bc});
  const double shortest = std::min({l_ab, l_ac, l_bc});
  if (!(shortest >= min_separation * min_separation) || !(longest > 0.0)) return true;
  // |ab × ac| = twice the area = longest side × height onto it.
  return ab.cross(ac).norm() < min_aspect * longest;
}

// The rigidity constraint for one pair: the distance between two points is
// the same in both frames, within the propagated standard deviation
// (first order: var(|p − q|) = uᵀ (Σp + Σq) u along the unit direction u).
bool PairIsRigid(const Eigen::Vector3d& p1i, const Eigen::Matrix3d& c1i, const Eigen::Vector3d& p1j,
                 const Eigen::Matrix3d& c1j, const Eigen::Vector3d& p2i, const Eigen::Matrix3d& c2i,
                 const Eigen::Vector3d& p2j, const Eigen::Matrix3d& c2j, double gate_chi2_1) {
  const Eigen::Vector3d d1 = p1i - p1j, d2 = p2i - p2j;
  const double n1 = d1.norm(), n2 = d2.norm();
  if (!(n1 > 0.0 && n2 > 0.0)) return false;
  const Eigen::Vector3d u1 = d1 / n1, u2 = d2 / n2;
  const double var = u1.dot((c1i + c1j) * u1) + u2.dot((c2i + c2j) * u2);
  const double diff = n1 - n2;
  return diff * diff <= gate_chi2_1 * var;
}

// εᵢᵀ Wᵢ εᵢ of every correspondence under `t`, the Mahalanobis norm of the
// residual (1) of the header; +infinity where Σ₁ᵢ + C Σ₂ᵢ Cᵀ is not positive
// definite.
void MahalanobisResiduals(std::span<const Eigen::Vector3d> p1, std::span<const Eigen::Matrix3d> c1,
                          std::span<const Eigen::Vector3d> p2, std::span<const Eigen::Matrix3d> c2, const Rigid3d& t,
                          std::span<double> residuals) {
  const Rotation9 r(t.RotationMatrix());
  for (size_t i = 0; i < p1.size(); ++i) residuals[i] = PointCost(r, t.translation, p1[i], c1[i], p2[i], c2[i]);
}

// Gates every correspondence under `t`: mask[i] = εᵢᵀ Wᵢ εᵢ ≤ threshold.
// Returns the count.
int Gate(std::span<const Eigen::Vector3d> p1, std::span<const Eigen::Matrix3d> c1, std::span<const Eigen::Vector3d> p2,
         std::span<const Eigen::Matrix3d> c2, const Rigid3d& t, double threshold, std::vector<bool>* mask) {
  std::vector<double> m2(p1.size());
  MahalanobisResiduals(p1, c1, p2, c2, t, m2);
  mask->assign(m2.size(), false);
  int count = 0;
  for (size_t i = 0; i < m2.size(); ++i) {
    if (m2[i] <= threshold) {
      (*mask)[i] = true;
      ++count;
    }
  }
  return count;
}

int CountTrue(const std::vector<bool>& mask) { return static_cast<int>(std::count(mask.begin(), mask.end(), true)); }

bool Used(const std::vector<bool>& mask, size_t i) { return mask.empty() || mask[i]; }

// Normal equations (3) of the ML cost (2) at t; false if some Σ₁ + C Σ₂ Cᵀ is
// not positive definite.
bool Linearize(std::span<const Eigen::Vector3d> p1, std::span<const Eigen::Matrix3d> c1,
               std::span<const Eigen::Vector3d> p2, std::span<const Eigen::Matrix3d> c2,
               const std::vector<bool>& mask, const Rigid3d& t, bool exact_gradient, Matrix6d* h, Vector6d* g,
               double* cost) {
  const Rotation9 r(t.RotationMatrix());
  // With ε = p₁ − q, q = R p₂ + t, and left perturbations (δt, δφ): the
  // Jacobian of q is A = [I | −[q]×], so Aᵀ W A = [[W, −W[q]×], [·, −[q]× W [q]×]]
  // and Aᵀ W ε = [W ε; q × W ε]. Upper triangle of H, row-major.
  double hh[6][6] = {};
  double gg[6] = {};
  double total = 0.0;
  const auto cross = [](const double a[3], const double b[3], double out[3]) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
  };
  for (size_t i = 0; i < p1.size(); ++i) {
    if (!Used(mask, i)) continue;
    double q[3];
    r.Transform(p2[i], t.translation, q);
    const double e[3] = {p1[i].x() - q[0], p1[i].y() - q[1], p1[i].z() - q[2]};
    const Sym3 s2 = r.Conjugate(c2[i]);
    Sym3 w;
    if (!InverseSpd3(Plus(c1[i], s2), &w)) return false;
    double we[3];
    w.Apply(e, we);
    hh[0][0] += w.xx, hh[0][1] += w.xy, hh[0][2] += w.xz, hh[1][1] += w.yy, hh[1][2] += w.yz, hh[2][2] += w.zz;
    for (int j = 0; j < 3; ++j) {
      // Column j of W [q]×: W (q × e_j).
      double qej[3] = {0.0, 0.0, 0.0}, unit[3] = {0.0, 0.0, 0.0}, wq[3], qwq[3];
      unit[j] = 1.0;
      cross(q, unit, qej);
      w.Apply(qej, wq);
      cross(q, wq, qwq);
      for (int k = 0; k < 3; ++k) hh[k][3 + j] -= wq[k];
      for (int k = 0; k <= j; ++k) hh[3 + k][3 + j] -= qwq[k];
    }
    double qwe[3];
    cross(q, we, qwe);
    for (int k = 0; k < 3; ++k) {
      gg[k] += we[k];
      gg[3 + k] += qwe[k];
    }
    // d(εᵀ W ε)/dφ through W(C): −2 (C Σ₂ Cᵀ w) × w, with w = W ε (header (3)).
    if (exact_gradient) {
      double s2we[3], extra[3];
      s2.Apply(we, s2we);
      cross(s2we, we, extra);
      for (int k = 0; k < 3; ++k) gg[3 + k] += extra[k];
    }
    total += e[0] * we[0] + e[1] * we[1] + e[2] * we[2];
  }
  for (int a = 0; a < 6; ++a) {
    (*g)(a) = gg[a];
    for (int b = a; b < 6; ++b) (*h)(a, b) = (*h)(b, a) = hh[a][b];
  }
  *cost = total;
  return true;
}

// Covariance H⁻¹ via the diagonally scaled information (metres and radians
// differ in scale); nullopt if H is singular to working precision.
std::optional<Matrix6d> InvertInformation(const Matrix6d& h) {
  Vector6d d;
  for (int k = 0; k < 6; ++k) {
    if (!(h(k, k) > 0.0) || !std::isfinite(h(k, k))) return std::nullopt;
    d(k) = 1.0 / std::sqrt(h(k, k));
  }
  const Matrix6d hs = d.asDiagonal() * h * d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Matrix6d> eig(hs);
  if (eig.info() != Eigen::Success) return std::nullopt;
  const Vector6d l = eig.eigenvalues();
  if (!(l(0) > 1e-12 * l(5))) return std::nullopt;
  const Matrix6d hs_inv = eig.eigenvectors() * l.cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
  Matrix6d cov = d.asDiagonal() * hs_inv * d.asDiagonal();
  return Matrix6d(0.5 * (cov + cov.transpose()));
}

void CheckSizes(size_t n1, size_t nc1, size_t n2, size_t nc2) {
  TRV_CHECK(n1 == nc1 && n1 == n2 && n1 == nc2)
      << "correspondence arrays differ in size: " << n1 << ", " << nc1 << ", " << n2 << ", " << nc2;
}

}  // namespace

// ---------------------------------------------------------------------------

std::optional<Rigid3d> RigidFromPointPairs(std::span<const Eigen::Vector3d> a, std::span<const Eigen::Vector3d> b,
                                           std::span<const double> weights) {
  TRV_CHECK_EQ(a.size(), b.size());
  TRV_CHECK(weights.empty() || weights.size() == a.size()) << "one weight per point pair";
  const size_t n = a.size();
  if (n < 3) return std::nullopt;
  auto weight = [&](size_t i) { return weights.empty() ? 1.0 : weights[i]; };
  double total = 0.0;
  int positive = 0;
  Eigen::Vector3d ca = Eigen::Vector3d::Zero(), cb = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    const double w = weight(i);
    TRV_CHECK(std::isfinite(w) && w >= 0.0) << "point pair weight " << w;
    if (w == 0.0) continue;
    total += w;
    ++positive;
    ca += w * a[i];
    cb += w * b[i];
  }
  if (positive < 3 || !(total > 0.0)) return std::nullopt;
  ca /= total;
  cb /= total;
  // Cross-covariance H = Σ w (b − b̄)(a − ā)ᵀ and the two scatter matrices.
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero(), sa = Eigen::Matrix3d::Zero(), sb = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    const double w = weight(i);
    if (w == 0.0) continue;
    const Eigen::Vector3d da = a[i] - ca, db = b[i] - cb;
    h.noalias() += w * db * da.transpose();
    sa.noalias() += w * da * da.transpose();
    sb.noalias() += w * db * db.transpose();
  }
  // The rotation is unique iff both sets span at least a plane.
  for (const Eigen::Matrix3d* s : {&sa, &sb}) {
    const Eigen::Vector3d l = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(*s, Eigen::EigenvaluesOnly).eigenvalues();
    if (!(l(2) > 0.0) || !(l(1) > 1e-14 * l(2))) return std::nullopt;  // spread ratio 1e-7
  }
  // H = U S Vᵀ  ⇒  R = V diag(1, 1, det(V Uᵀ)) Uᵀ maximises tr(R H) over
  // rotations (Arun et al. 1987; Umeyama 1991, eq. 39-40).
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d& u = svd.matrixU();
  const Eigen::Matrix3d& v = svd.matrixV();
  Eigen::Vector3d diag(1.0, 1.0, (v * u.transpose()).determinant() < 0.0 ? -1.0 : 1.0);
  const Eigen::Matrix3d r = v * diag.asDiagonal() * u.transpose();
  return Rigid3d(r, ca - r * cb);
}

// ---------------------------------------------------------------------------

double ChiSquareCdf(double x, int dof) {
  TRV_CHECK_GE(dof, 1);
  if (!(x > 0.0)) return 0.0;
  // Regularised lower incomplete gamma P(k/2, x/2) by its power series
  // (Abramowitz & Stegun 6.5.29), summed in order of growing terms.
  const double a = 0.5 * dof;
  const double z = 0.5 * x;
  if (z > a + 40.0 * std::sqrt(a) + 200.0) return 1.0;  // tail below 1e-300
  double term = 1.0 / a;
  double sum = term;
  for (int n = 1; n < 100000; ++n) {
    term *= z / (a + n);
    sum += term;
    if (term < sum * 1e-17) break;
  }
  const double log_p = a * std::log(z) - z - std::lgamma(a) + std::log(sum);
  return std::min(1.0, std::exp(log_p));
}

double ChiSquareQuantile(double p, int dof) {
  TRV_CHECK(p > 0.0 && p < 1.0) << "chi-square quantile of p = " << p;
  double lo = 0.0, hi = dof + 10.0;
  while (ChiSquareCdf(hi, dof) < p) hi *= 2.0;
  for (int k = 0; k < 200 && hi - lo > 1e-14 * hi; ++k) {
    const double mid = 0.5 * (lo + hi);
    (ChiSquareCdf(mid, dof) < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

// ---------------------------------------------------------------------------

void RansacOptions::Check() const {
  loop.Check();
  constexpr const char* kOwner = "RansacOptions";
  if (!(inlier_probability > 0.0 && inlier_probability < 1.0)) {
    throw OptionError(kOwner, "inlier_probability", fmt::format("a probability in (0, 1), got {}", inlier_probability));
  }
  if (!(std::isfinite(min_sample_separation_m) && min_sample_separation_m >= 0.0)) {
    throw OptionError(kOwner, "min_sample_separation_m",
                      fmt::format("a finite distance >= 0 in metres, got {}", min_sample_separation_m));
  }
  if (!(min_sample_aspect >= 0.0 && min_sample_aspect < 0.866)) {
    throw OptionError(kOwner, "min_sample_aspect", fmt::format("a ratio in [0, 0.866), got {}", min_sample_aspect));
  }
}

void RansacOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "RansacOptions");
  {
    OptionsBinder::Scope loop_scope(b, "RansacLoopOptions");
    b.Add("ransac-max-iterations", &loop.max_iterations, "max_iterations", "VO RANSAC: most samples drawn");
    b.Add("ransac-min-iterations", &loop.min_iterations, "min_iterations",
          "VO RANSAC: fewest samples drawn before adaptive stopping");
    b.Add("ransac-confidence", &loop.confidence, "confidence",
          "VO RANSAC: stop once an all-inlier sample was drawn with this probability");
  }
  b.Add("ransac-inlier-probability", &inlier_probability, "inlier_probability",
        "VO RANSAC: a true match passes the Mahalanobis inlier gate with this probability");
  {
    OptionsBinder::Scope loop_scope(b, "RansacLoopOptions");
    b.Add("ransac-seed", &loop.random_seed, "random_seed", "VO RANSAC: random seed");
  }
}

namespace {

// The 3-point rigid motion for the generic loop (geometry/ransac.h): a datum
// is a correspondence, a model cam1_from_cam2, the residual εᵀ W ε of (1) in
// the header (gated at χ²₃), local optimisation a few Gauss–Newton
// iterations of (3) over the inliers.
class RigidMotionEstimator {
 public:
  using Model = Rigid3d;
  static constexpr int kMinSampleSize = 3;

  RigidMotionEstimator(std::span<const Eigen::Vector3d> p1, std::span<const Eigen::Matrix3d> c1,
                       std::span<const Eigen::Vector3d> p2, std::span<const Eigen::Matrix3d> c2,
                       const RansacOptions& options)
      : p1_(p1), c1_(c1), p2_(p2), c2_(c2), options_(options),
        rigidity_gate_(ChiSquareQuantile(options.inlier_probability, 1)) {
    lo_options_.max_iterations = 3;
    lo_options_.step_tolerance = 1e-6;
  }

  size_t NumData() const { return p1_.size(); }

  // Degenerate: too close or nearly collinear in either frame; rejected: the
  // pairwise distances disagree between the frames (rigidity check).
  SampleValidity CheckSample(std::span<const size_t> idx) const {
    Eigen::Vector3d s1[3], s2[3];
    Gather(idx, s1, s2);
    if (SampleDegenerate(s1[0], s1[1], s1[2], options_.min_sample_separation_m, options_.min_sample_aspect) ||
        SampleDegenerate(s2[0], s2[1], s2[2], options_.min_sample_separation_m, options_.min_sample_aspect)) {
      return SampleValidity::kDegenerate;
    }
    if (options_.rigidity_check) {
      for (int k = 0; k < 3; ++k) {
        const size_t i = idx[k], j = idx[(k + 1) % 3];
        if (!PairIsRigid(p1_[i], c1_[i], p1_[j], c1_[j], p2_[i], c2_[i], p2_[j], c2_[j], rigidity_gate_)) {
          return SampleValidity::kRejected;
        }
      }
    }
    return SampleValidity::kValid;
  }

  std::optional<Rigid3d> Estimate(std::span<const size_t> idx) const {
    Eigen::Vector3d s1[3], s2[3];
    Gather(idx, s1, s2);
    return RigidFromPointPairs(std::span<const Eigen::Vector3d>(s1, 3), std::span<const Eigen::Vector3d>(s2, 3));
  }

  // εᵢᵀ Wᵢ εᵢ, gated at χ²₃(inlier_probability).
  void Residuals(const Rigid3d& t, std::span<double> residuals) const {
    MahalanobisResiduals(p1_, c1_, p2_, c2_, t, residuals);
  }

  std::optional<Rigid3d> LocalOptimize(const Rigid3d& t, const std::vector<bool>& inliers) const {
    const MlRefinementReport lo = RefineMotionMaximumLikelihood(p1_, c1_, p2_, c2_, inliers, t, lo_options_);
    if (!lo.success) return std::nullopt;
    return lo.cam1_from_cam2;
  }

 private:
  void Gather(std::span<const size_t> idx, Eigen::Vector3d* s1, Eigen::Vector3d* s2) const {
    for (int k = 0; k < 3; ++k) {
      s1[k] = p1_[idx[k]];
      s2[k] = p2_[idx[k]];
    }
  }

  std::span<const Eigen::Vector3d> p1_;
  std::span<const Eigen::Matrix3d> c1_;
  std::span<const Eigen::Vector3d> p2_;
  std::span<const Eigen::Matrix3d> c2_;
  const RansacOptions& options_;
  double rigidity_gate_;            // χ²₁(inlier_probability)
  MlRefinementOptions lo_options_;  // a few Gauss–Newton iterations per local optimisation round
};

static_assert(RansacSampleChecker<RigidMotionEstimator> && RansacLocalOptimizer<RigidMotionEstimator>);

}  // namespace

RansacReport RansacRigidMotion(std::span<const Eigen::Vector3d> p1, std::span<const Eigen::Matrix3d> c1,
                               std::span<const Eigen::Vector3d> p2, std::span<const Eigen::Matrix3d> c2,
                               const RansacOptions& options, int min_inliers) {
  CheckSizes(p1.size(), c1.size(), p2.size(), c2.size());
  options.Check();
  TRV_CHECK_GE(min_inliers, 3);
  RansacReport report;
  const size_t n = p1.size();
  report.inlier_mask.assign(n, false);
  report.inlier_threshold = ChiSquareQuantile(options.inlier_probability, 3);
  if (n < 3) {
    report.failure_reason = fmt::format("too few correspondences for RANSAC: {} (a sample needs 3)", n);
    return report;
  }

  // The loop's settings as given, with the gate and the consensus size of
  // this problem; each local optimisation round is at most
  // lo_options_.max_iterations Gauss–Newton steps (growth usually stops sooner).
  RansacLoopOptions loop_options = options.loop;
  loop_options.inlier_threshold = report.inlier_threshold;
  loop_options.min_inliers = min_inliers;
  RansacLoopReport<Rigid3d> loop = RansacLoop(RigidMotionEstimator(p1, c1, p2, c2, options), loop_options);

  report.num_iterations = loop.num_iterations;
  report.num_degenerate_samples = loop.num_degenerate_samples;
  report.num_rigidity_rejected = loop.num_rejected_samples;
  report.num_local_optimizations = loop.num_local_optimizations;
  report.num_inliers = loop.num_inliers;
  if (loop.model) {
    report.cam1_from_cam2 = *loop.model;
    report.inlier_mask = std::move(loop.inlier_mask);
  }
  switch (loop.status) {
    case RansacLoopStatus::kSuccess:
      report.success = true;
      break;
    case RansacLoopStatus::kTooFewData:  // n ≥ 3 here
      report.failure_reason = loop.failure_reason;
      break;
    case RansacLoopStatus::kNoValidSample:
      report.failure_reason = fmt::format(
          "no usable RANSAC sample among {} drawn: {} degenerate (points closer than {} m or nearly collinear), {} "
          "failed the rigidity check (pairwise distances differ between the frames)",
          report.num_iterations, report.num_degenerate_samples, options.min_sample_separation_m,
          report.num_rigidity_rejected);
      break;
    case RansacLoopStatus::kTooFewInliers:
      report.failure_reason = fmt::format("no RANSAC consensus: the best motion has {} inliers of {} (need {})",
                                          report.num_inliers, n, min_inliers);
      break;
  }
  return report;
}

// ---------------------------------------------------------------------------

void MlRefinementOptions::Check() const {
  if (max_iterations < 1) {
    throw OptionError("MlRefinementOptions", "max_iterations", fmt::format("at least 1, got {}", max_iterations));
  }
  if (!(std::isfinite(step_tolerance) && step_tolerance > 0.0)) {
    throw OptionError("MlRefinementOptions", "step_tolerance",
                      fmt::format("a positive number, got {}", step_tolerance));
  }
}

void MlRefinementOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "MlRefinementOptions");
  b.Add("ml-max-iterations", &max_iterations, "max_iterations",
        "VO maximum-likelihood refinement: most Gauss-Newton iterations");
}

double MotionCost(std::span<const Eigen::Vector3d> p1, std::span<const Eigen::Matrix3d> c1,
                  std::span<const Eigen::Vector3d> p2, std::span<const Eigen::Matrix3d> c2,
                  const std::vector<bool>& mask, const Rigid3d& t) {
  CheckSizes(p1.size(), c1.size(), p2.size(), c2.size());
  TRV_CHECK(mask.empty() || mask.size() == p1.size());
  const Rotation9 r(t.RotationMatrix());
  double cost = 0.0;
  for (size_t i = 0; i < p1.size(); ++i) {
    if (Used(mask, i)) cost += PointCost(r, t.translation, p1[i], c1[i], p2[i], c2[i]);
  }
  return cost;
}

MlRefinementReport RefineMotionMaximumLikelihood(std::span<const Eigen::Vector3d> p1,
                                                 std::span<const Eigen::Matrix3d> c1,
                                                 std::span<const Eigen::Vector3d> p2,
                                                 std::span<const Eigen::Matrix3d> c2, const std::vector<bool>& mask,
                                                 const Rigid3d& initial, const MlRefinementOptions& options) {
  CheckSizes(p1.size(), c1.size(), p2.size(), c2.size());
  TRV_CHECK(mask.empty() || mask.size() == p1.size());
  options.Check();
  MlRefinementReport report;
  report.cam1_from_cam2 = initial;
  const int used = mask.empty() ? static_cast<int>(p1.size()) : CountTrue(mask);
  if (used < 3) {
    report.failure_reason = fmt::format("maximum-likelihood refinement needs at least 3 correspondences, got {}", used);
    return report;
  }
  // Two phases. First the classic iteratively reweighted Gauss–Newton:
  // Wᵢ recomputed from the current C, but held fixed in the gradient, which
  // is robust from a distant start (far from the solution the exact
  // gradient's W term is large and not modelled by H). Once the steps are
  // small, the exact gradient of (2), so the iteration ends at the true
  // minimiser; near it that term is O(σ / range) of the total and the
  // convergence stays fast.
  constexpr double kExactPhaseStep = 1e-6;  // metres and radians
  const char* const kNotPd = "maximum-likelihood refinement: a residual covariance is not positive definite";
  Rigid3d t = initial;
  Matrix6d h;
  Vector6d g;
  double cost = 0.0;
  bool exact = false;
  for (int it = 0;; ++it) {
    if (!Linearize(p1, c1, p2, c2, mask, t, exact, &h, &g, &cost)) {
      report.failure_reason = kNotPd;
      return report;
    }
    if (it == 0) report.initial_cost = cost;
    if (report.iterations >= options.max_iterations) break;
    const Eigen::LDLT<Matrix6d> ldlt(h);
    Vector6d delta = ldlt.solve(g);
    if (ldlt.info() != Eigen::Success || !delta.allFinite()) break;  // singular: reported below
    // Backtracking: δ = H⁻¹ g is a descent direction of (2) in the exact
    // phase; halve it until the cost does not increase (beyond round-off).
    bool accepted = false;
    Rigid3d t_new;
    for (int halving = 0; halving < 30 && !accepted; ++halving) {
      t_new = ExpSE3(delta) * t;
      accepted = MotionCost(p1, c1, p2, c2, mask, t_new) <= cost * (1.0 + 1e-12) + 1e-300;
      if (!accepted) delta *= 0.5;
    }
    if (!accepted) {
      if (exact) {  // at the minimum to working precision
        report.converged = true;
        break;
      }
      exact = true;
      continue;
    }
    t = t_new;
    ++report.iterations;
    const double step_rho = delta.head<3>().norm(), step_phi = delta.tail<3>().norm();
    if (exact && step_rho < options.step_tolerance && step_phi < options.step_tolerance) {
      report.converged = true;
      if (!Linearize(p1, c1, p2, c2, mask, t, exact, &h, &g, &cost)) {
        report.failure_reason = kNotPd;
        return report;
      }
      break;
    }
    if (step_rho < kExactPhaseStep && step_phi < kExactPhaseStep) exact = true;
  }
  const std::optional<Matrix6d> cov = InvertInformation(h);
  if (!cov) {
    report.failure_reason =
        "maximum-likelihood refinement: the information matrix is singular (the motion is not observable from "
        "these points, e.g. they are collinear)";
    return report;
  }
  report.success = true;
  report.cam1_from_cam2 = t;
  report.covariance = *cov;
  report.final_cost = cost;
  return report;
}

// ---------------------------------------------------------------------------

void StereoMotionOptions::Check() const {
  ransac.Check();
  refinement.Check();
  if (min_inliers < 3) {
    throw OptionError("StereoMotionOptions", "min_inliers", fmt::format("at least 3, got {}", min_inliers));
  }
  if (max_refinement_rounds < 1) {
    throw OptionError("StereoMotionOptions", "max_refinement_rounds",
                      fmt::format("at least 1, got {}", max_refinement_rounds));
  }
}

void StereoMotionOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "StereoMotionOptions");
  ransac.Bind(b);
  refinement.Bind(b);
  b.Add("min-inliers", &min_inliers, "min_inliers", "VO: fewest inliers for a step's motion to count as found");
}

namespace {

// Takes a refinement's estimate over `mask` into `result`, with the fit
// statistics of the inliers (RMS residual, χ² per degree of freedom).
void AdoptRefinement(std::span<const Eigen::Vector3d> p1, std::span<const Eigen::Vector3d> p2,
                     const MlRefinementReport& ml, std::vector<bool> mask, StereoMotionResult* result) {
  result->cam1_from_cam2 = ml.cam1_from_cam2;
  result->covariance = ml.covariance;
  result->inlier_mask = std::move(mask);
  result->inliers = CountTrue(result->inlier_mask);
  result->final_cost = ml.final_cost;
  result->refinement_converged = ml.converged;
  const Eigen::Matrix3d r = ml.cam1_from_cam2.RotationMatrix();
  double sq = 0.0;
  for (size_t i = 0; i < p1.size(); ++i) {
    if (result->inlier_mask[i]) sq += (p1[i] - (r * p2[i] + ml.cam1_from_cam2.translation)).squaredNorm();
  }
  result->rms_error_m = std::sqrt(sq / std::max(1, result->inliers));
  const int dof = 3 * result->inliers - 6;
  result->chi2_per_dof = dof > 0 ? result->final_cost / dof : 0.0;
}

}  // namespace

StereoMotionResult EstimateStereoMotion(std::span<const Eigen::Vector3d> p1, std::span<const Eigen::Matrix3d> c1,
                                        std::span<const Eigen::Vector3d> p2, std::span<const Eigen::Matrix3d> c2,
                                        const StereoMotionOptions& options) {
  CheckSizes(p1.size(), c1.size(), p2.size(), c2.size());
  options.Check();
  StereoMotionResult result;
  const size_t n = p1.size();
  result.num_correspondences = static_cast<int>(n);
  result.inlier_mask.assign(n, false);
  auto fail = [&](std::string reason) {
    result.success = false;
    result.failure_reason = std::move(reason);
    result.cam1_from_cam2 = Rigid3d::Identity();
    result.covariance.setZero();
    return result;
  };

  if (n < static_cast<size_t>(options.min_inliers)) {
    return fail(fmt::format("too few correspondences: {} (need at least {})", n, options.min_inliers));
  }
  for (size_t i = 0; i < n; ++i) {
    if (!p1[i].allFinite() || !p2[i].allFinite()) return fail(fmt::format("correspondence {}: non-finite point", i));
    if (Eigen::LLT<Eigen::Matrix3d>(c1[i]).info() != Eigen::Success ||
        Eigen::LLT<Eigen::Matrix3d>(c2[i]).info() != Eigen::Success || !c1[i].allFinite() || !c2[i].allFinite()) {
      return fail(fmt::format("correspondence {}: point covariance not positive definite", i));
    }
  }
  if (IsCollinear(p1) || IsCollinear(p2)) {
    return fail("the points are collinear or coincident: the rotation about their line is not observable");
  }

  result.ransac = RansacRigidMotion(p1, c1, p2, c2, options.ransac, options.min_inliers);
  result.ransac_iterations = result.ransac.num_iterations;
  if (!result.ransac.success) return fail(result.ransac.failure_reason);

  // Start: the SVD alignment of the RANSAC inliers with scalar weights
  // 3 / tr(Σ₁ + Σ₂) (inverse mean variance), a better start than the
  // minimal sample; the ML refinement does the rest.
  std::vector<bool> mask = result.ransac.inlier_mask;
  Rigid3d t = result.ransac.cam1_from_cam2;
  {
    std::vector<double> weights(n, 0.0);
    for (size_t i = 0; i < n; ++i) {
      if (mask[i]) weights[i] = 3.0 / (c1[i].trace() + c2[i].trace());
    }
    if (const std::optional<Rigid3d> start = RigidFromPointPairs(p1, p2, weights)) {
      if (MotionCost(p1, c1, p2, c2, mask, *start) < MotionCost(p1, c1, p2, c2, mask, t)) t = *start;
    }
  }

  // Rounds of refine + re-gate to a stable inlier set, each stopping when the
  // frozen-weight phase has converged (1 µm / 1 µrad); then one exact-
  // gradient refinement to full tolerance on the final set.
  const double gate = result.ransac.inlier_threshold;
  MlRefinementOptions rounds_options = options.refinement;
  rounds_options.step_tolerance = std::max(options.refinement.step_tolerance, 1e-6);
  MlRefinementReport ml;
  for (int round = 1;; ++round) {
    ml = RefineMotionMaximumLikelihood(p1, c1, p2, c2, mask, t, rounds_options);
    result.refinement_iterations += ml.iterations;
    result.refinement_rounds = round;
    if (!ml.success) return fail(ml.failure_reason);
    t = ml.cam1_from_cam2;
    if (round >= options.max_refinement_rounds) break;
    std::vector<bool> regated;
    const int count = Gate(p1, c1, p2, c2, t, gate, &regated);
    if (regated == mask || count < options.min_inliers) break;
    mask = std::move(regated);
  }
  if (rounds_options.step_tolerance != options.refinement.step_tolerance) {
    ml = RefineMotionMaximumLikelihood(p1, c1, p2, c2, mask, t, options.refinement);
    result.refinement_iterations += ml.iterations;
    if (!ml.success) return fail(ml.failure_reason);
    t = ml.cam1_from_cam2;
  }

  result.success = true;
  AdoptRefinement(p1, p2, ml, std::move(mask), &result);  // ml.cam1_from_cam2 == t
  return result;
}

// ---------------------------------------------------------------------------

void StereoStepOptions::Check() const {
  triangulation.Check();
  motion.Check();
}

void StereoStepOptions::Bind(OptionsBinder& b) {
  OptionsBinder::Scope scope(b, "StereoStepOptions");
  triangulation.Bind(b);
  motion.Bind(b);
  b.Add("fused-covariances", &fused_covariances, "fused_covariances",
        "re-weight each point by its covariance at the fused estimate of its position, then refine again");
}

namespace {

// The covariance of a point at `x` (left rectified camera frame), as its
// triangulation from a noise-free observation of it would give; nullopt
// when that observation is not triangulable (behind, too far, ...).
std::optional<Eigen::Matrix3d> CovarianceAt(const RectifiedGeometry& g, const Eigen::Vector3d& x,
                                            const TriangulationOptions& options) {
  if (!(x.z() > 0.0)) return std::nullopt;
  const TriangulatedPoint t = Triangulate(g, ProjectToStereo(g, x), options);
  if (!t.ok()) return std::nullopt;
  return t.covariance;
}

// Refines `motion` once more with every inlier's covariances evaluated at
// the fused estimate of its position (StereoStepOptions::fused_covariances).
void RefineWithFusedCovariances(const RectifiedGeometry& g, std::span<const Eigen::Vector3d> p1,
                                std::span<const Eigen::Matrix3d> c1, std::span<const Eigen::Vector3d> p2,
                                std::span<const Eigen::Matrix3d> c2, const StereoStepOptions& options,
                                StereoMotionResult* motion) {
  const size_t n = p1.size();
  const Rigid3d& t = motion->cam1_from_cam2;
  const Rigid3d t_inv = t.Inverse();
  const Eigen::Matrix3d r = t.RotationMatrix();
  std::vector<Eigen::Matrix3d> f1(c1.begin(), c1.end()), f2(c2.begin(), c2.end());
  for (size_t i = 0; i < n; ++i) {
    if (!motion->inlier_mask[i]) continue;
    // Both measurements of the point in frame 1, fused by their information.
    Eigen::Matrix3d w1, w2;
    if (!InverseSpd3(c1[i], &w1) || !InverseSpd3(r * c2[i] * r.transpose(), &w2)) continue;
    const Eigen::Vector3d x = (w1 + w2).ldlt().solve(w1 * p1[i] + w2 * (t * p2[i]));
    const std::optional<Eigen::Matrix3d> a = CovarianceAt(g, x, options.triangulation);
    const std::optional<Eigen::Matrix3d> b = CovarianceAt(g, t_inv * x, options.triangulation);
    if (!a || !b) continue;
    f1[i] = *a;
    f2[i] = *b;
  }
  // Gated again with these covariances: a far point can pass the gate on the
  // spread of its own noisy triangulation although its two measurements
  // disagree by metres; at the fused position it is precise, and rejected.
  std::vector<bool> mask(n, false);
  int inliers = 0;
  for (size_t i = 0; i < n; ++i) {
    if (!motion->inlier_mask[i]) continue;
    const Eigen::Vector3d e = p1[i] - t * p2[i];
    if (Mahalanobis2(e, f1[i] + r * f2[i] * r.transpose()) > motion->ransac.inlier_threshold) continue;
    mask[i] = true;
    ++inliers;
  }
  if (inliers < options.motion.min_inliers) return;  // keep the estimate with the measured covariances
  const MlRefinementReport ml = RefineMotionMaximumLikelihood(p1, f1, p2, f2, mask, t, options.motion.refinement);
  motion->refinement_iterations += ml.iterations;
  if (!ml.success) return;  // keep the estimate with the measured covariances
  AdoptRefinement(p1, p2, ml, std::move(mask), motion);
}

}  // namespace

StereoStepResult EstimateStereoStep(const RectifiedGeometry& geometry, std::span<const StereoObservation> frame1,
                                    std::span<const StereoObservation> frame2, const StereoStepOptions& options) {
  TRV_CHECK_EQ(frame1.size(), frame2.size()) << "one observation per match in each frame";
  options.Check();
  StereoStepResult step;
  step.num_matches = static_cast<int>(frame1.size());
  const TriangulationBatch t1 = TriangulateAll(geometry, frame1, options.triangulation);
  const TriangulationBatch t2 = TriangulateAll(geometry, frame2, options.triangulation);
  std::vector<Eigen::Vector3d> p1, p2;
  std::vector<Eigen::Matrix3d> c1, c2;
  for (size_t i = 0; i < frame1.size(); ++i) {
    const TriangulatedPoint& a = t1.points[i];
    const TriangulatedPoint& b = t2.points[i];
    ++step.rejected1[static_cast<int>(a.status)];
    ++step.rejected2[static_cast<int>(b.status)];
    if (!a.ok() || !b.ok()) continue;
    p1.push_back(a.point);
    c1.push_back(a.covariance);
    p2.push_back(b.point);
    c2.push_back(b.covariance);
    step.match_index.push_back(static_cast<int>(i));
  }
  step.rejected1[0] = step.rejected2[0] = 0;
  step.num_triangulated = static_cast<int>(p1.size());
  step.motion = EstimateStereoMotion(p1, c1, p2, c2, options.motion);
  if (step.motion.success && options.fused_covariances) {
    RefineWithFusedCovariances(geometry, p1, c1, p2, c2, options, &step.motion);
  }
  step.match_inlier.assign(frame1.size(), false);
  std::vector<double> depths;
  for (size_t k = 0; k < step.match_index.size(); ++k) {
    if (!step.motion.inlier_mask[k]) continue;
    step.match_inlier[static_cast<size_t>(step.match_index[k])] = true;
    depths.push_back(p1[k].z());
  }
  if (!depths.empty()) {
    const auto mid = depths.begin() + static_cast<std::ptrdiff_t>(depths.size() / 2);
    std::nth_element(depths.begin(), mid, depths.end());
    step.median_depth1_m = *mid;
  }
  return step;
}

nlohmann::json StereoStepSummary(const StereoStepResult& step) {
  const StereoMotionResult& m = step.motion;
  nlohmann::json rejected1 = nlohmann::json::object(), rejected2 = nlohmann::json::object();
  for (int s = 1; s < kNumTriangulationStatus; ++s) {
    const char* name = TriangulationStatusName(static_cast<TriangulationStatus>(s));
    rejected1[name] = step.rejected1[s];
    rejected2[name] = step.rejected2[s];
  }
  nlohmann::json out = {
      {"matches", step.num_matches},
      {"triangulated", step.num_triangulated},
      {"rejected_frame1", rejected1},
      {"rejected_frame2", rejected2},
      {"success", m.success},
      {"inliers", m.inliers},
      {"ransac_iterations", m.ransac_iterations},
      {"refinement_iterations", m.refinement_iterations},
      {"refinement_rounds", m.refinement_rounds},
      {"final_cost", m.final_cost},
      {"chi2_per_dof", m.chi2_per_dof},
      {"rms_error_m", m.rms_error_m},
      {"median_inlier_depth_m", step.median_depth1_m},
  };
  if (!m.success) {
    out["failure_reason"] = m.failure_reason;
    return out;
  }
  const Eigen::Vector3d t = m.cam1_from_cam2.translation;
  const Eigen::Vector3d phi = LogSO3(m.cam1_from_cam2.rotation);
  const Vector6d sigma = m.covariance.diagonal().cwiseMax(0.0).cwiseSqrt();
  out["translation_m"] = {t.x(), t.y(), t.z()};
  out["rotation_vector_rad"] = {phi.x(), phi.y(), phi.z()};
  out["sigma_rho_m"] = {sigma(0), sigma(1), sigma(2)};
  out["sigma_phi_rad"] = {sigma(3), sigma(4), sigma(5)};
  return out;
}

}  // namespace traverse
