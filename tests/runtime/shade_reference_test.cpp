// The reference shading (shade_reference.hpp, METHOD.md §5 steps 0-5 and §6) against independent
// answers: closed forms, and direct quadrature over the sphere in WORLD space of
//   ∫ ρ(s·axis) h(Fᵀ s) L(s) ds
// with h the lobes' function (Legendre polynomials, written out here) and L the SH lighting
// (sh_eval_unit). Both are band-limited (order 4), so the operator path is exact:
// t·L* = Σ_ij L*_i M_ij v*_j = ∫ ρ (Σ L*_i y_i)(Σ v*_j y_j) ds, since M_ij = ∫ ρ y_i y_j; the
// quadrature (Gauss-Legendre in z = s·axis, substituted z = u² on hemispheres so that z^α dz
// is polynomial in u for the α tested, × uniform φ, exact for the trigonometric degree 6 of
// h·L) must match it to rounding.
#include <gtest/gtest.h>

#include "quadrature.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <random>

#include "shading_cases.hpp"
#include "test_support.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/shade_reference.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;

namespace {

constexpr double kPi = 3.14159265358979323846;

using zhskin::test::expect_error;  // tests/support/test_support.hpp

// ---- independent quadrature -------------------------------------------------------------

// Gauss-Legendre nodes and weights on [a, b] (Newton on P_n from the three-term recurrence).
struct Rule {
  std::vector<double> z, w;  // z nodes; w weights including the kernel value
};
void gauss_legendre(int n, double a, double b, std::vector<double>& x, std::vector<double>& w) {
  const zhskin::test::GaussLegendre g = zhskin::test::gauss_legendre(n, a, b);  // tests/support/quadrature.hpp
  x = g.x;
  w = g.w;
}

// ∫_0^1 ρ(z) (.) dz with z = u²: dz = 2u du (polynomial in u when ρ = z^α, 2α integer).
Rule hemisphere_rule(const std::function<double(double)>& rho, int n) {
  std::vector<double> u, wu;
  gauss_legendre(n, 0, 1, u, wu);
  Rule r;
  for (int i = 0; i < n; ++i) {
    r.z.push_back(u[i] * u[i]);
    r.w.push_back(wu[i] * 2 * u[i] * rho(u[i] * u[i]));
  }
  return r;
}
Rule phong_rule(double alpha, int n = 200) {
  return hemisphere_rule([alpha](double z) { return (alpha + 1) / (2 * kPi) * std::pow(z, alpha); }, n);
}
// Smooth kernel on [-1, 1]: two panels.
Rule sphere_rule(const std::function<double(double)>& rho, int n = 100) {
  Rule r;
  for (auto [a, b] : {std::pair{-1.0, 0.0}, std::pair{0.0, 1.0}}) {
    std::vector<double> x, w;
    gauss_legendre(n, a, b, x, w);
    for (int i = 0; i < n; ++i) {
      r.z.push_back(x[i]);
      r.w.push_back(w[i] * rho(x[i]));
    }
  }
  return r;
}

// An orthonormal pair perpendicular to unit w (built here, not with the library's frames).
void perpendiculars(const Vec3& w, Vec3& e1, Vec3& e2) {
  const Vec3 helper = std::abs(w.x()) < 0.6 ? Vec3::UnitX() : Vec3::UnitY();
  e1 = (helper - helper.dot(w) * w).normalized();
  e2 = w.cross(e1);
}

// Σ over (z, φ) of w_z (2π/Nφ) f(s), s = z w + sqrt(1-z²)(cos φ e1 + sin φ e2): the integral
// of ρ(s·w) f(s) over the sphere. Also returns ∫ ρ |f| (the scale for tolerances).
struct Integral {
  Eigen::Vector3d value = Eigen::Vector3d::Zero();
  double magnitude = 0;
};
Integral integrate_about(const Vec3& axis, const Rule& rule, const std::function<Eigen::Vector3d(const Vec3&)>& f,
                         int nphi = 16) {
  Vec3 e1, e2;
  const Vec3 w = axis.normalized();
  perpendiculars(w, e1, e2);
  Integral out;
  for (std::size_t k = 0; k < rule.z.size(); ++k) {
    const double z = rule.z[k], sz = std::sqrt(std::max(0.0, 1 - z * z));
    for (int j = 0; j < nphi; ++j) {
      const double phi = 2 * kPi * (j + 0.5) / nphi;
      const Vec3 s = z * w + sz * (std::cos(phi) * e1 + std::sin(phi) * e2);
      const Eigen::Vector3d v = f(s);
      const double weight = rule.w[k] * 2 * kPi / nphi;
      out.value += weight * v;
      out.magnitude += std::abs(weight) * v.cwiseAbs().maxCoeff();
    }
  }
  return out;
}

// L(s) per channel from SH coefficients in world space.
Eigen::Vector3d eval_L(const ShLighting& L, const Vec3& s) {
  double y[16];
  sh_eval_unit(s.x(), s.y(), s.z(), y);
  Eigen::Vector3d out = Eigen::Vector3d::Zero();
  for (int i = 0; i < 16; ++i) out += y[i] * L.row(i).transpose();
  return out;
}
// Legendre P_0..P_3.
double legendre(int l, double x) {
  switch (l) {
    case 0: return 1;
    case 1: return x;
    case 2: return 0.5 * (3 * x * x - 1);
    default: return 0.5 * (5 * x * x * x - 3 * x);
  }
}
// h(s) = Σ_x Σ_l g_l sqrt((2l+1)/4π) P_l(a·s), s in the lobes' frame (METHOD.md §3).
double eval_h(const std::vector<ZhLobe>& lobes, const Vec3& s) {
  double h = 0;
  for (const ZhLobe& lobe : lobes) {
    const double c = lobe.axis.normalized().dot(s);
    for (int l = 0; l < 4; ++l) h += lobe.g(l) * std::sqrt((2 * l + 1) / (4 * kPi)) * legendre(l, c);
  }
  return h;
}
// The hemisphere's SH in the vertex frame, from the closed form of the brief (√π, √(3π)/2, -√(7π)/8).
ShVector hemisphere_closed_form() {
  ShVector v = ShVector::Zero();
  v(0) = std::sqrt(kPi);
  v(2) = std::sqrt(3 * kPi) / 2;
  v(12) = -std::sqrt(7 * kPi) / 8;
  return v;
}
double eval_sh(const ShVector& v, const Vec3& s) {
  double y[16];
  sh_eval_unit(s.x(), s.y(), s.z(), y);
  double out = 0;
  for (int i = 0; i < 16; ++i) out += v(i) * y[i];
  return out;
}

// ---- random inputs --------------------------------------------------------------------

struct Scene {
  Mat3 F;  // [t b n]
  Vec3 p, eye;
  std::vector<ZhLobe> lobes;
  ShLighting L;
};

Vec3 random_unit(std::mt19937& rng) {
  std::normal_distribution<double> N;
  Vec3 v(N(rng), N(rng), N(rng));
  return v.normalized();
}

Scene random_scene(std::mt19937& rng) {
  std::normal_distribution<double> N;
  std::uniform_real_distribution<double> U(-1, 1);
  Scene s;
  s.F = Eigen::Quaterniond(N(rng), N(rng), N(rng), N(rng)).normalized().toRotationMatrix();
  s.p = Vec3(U(rng), U(rng), U(rng));
  // An eye mostly in front of the surface (n·ω_o > 0), at distance 2..5.
  Vec3 d = random_unit(rng);
  if (d.dot(s.F.col(2)) < 0.2) d = (d + 1.5 * s.F.col(2)).normalized();
  s.eye = s.p + (2 + 3 * (U(rng) + 1) / 2) * d;
  for (int x = 0; x < 2; ++x) {
    ZhLobe lobe;
    lobe.axis = random_unit(rng);
    lobe.g = Eigen::Vector4d(x == 0 ? 1.0 + U(rng) * 0.5 : 0.0, U(rng), U(rng), U(rng));
    s.lobes.push_back(lobe);
  }
  for (int i = 0; i < 16; ++i)
    for (int c = 0; c < 3; ++c) s.L(i, c) = (i == 0 ? 2.0 : 0.0) + U(rng);
  return s;
}

Vec3 reflection(const Scene& s) {
  const Vec3 n = s.F.col(2), wo = (s.eye - s.p).normalized();
  return 2 * n.dot(wo) * n - wo;
}

// ∫ ρ(s·axis) h(Fᵀ s) L(s) ds.
Integral brute_force(const Scene& s, const Vec3& axis, const Rule& rule) {
  return integrate_about(axis, rule, [&](const Vec3& d) -> Eigen::Vector3d { return eval_h(s.lobes, s.F.transpose() * d) * eval_L(s.L, d); });
}

void expect_close(const Eigen::Vector3d& got, const Integral& want, double rel, const std::string& what) {
  for (int c = 0; c < 3; ++c)
    EXPECT_NEAR(got(c), want.value(c), rel * std::max(1.0, want.magnitude)) << what << " channel " << c;
}

ShLighting constant_one() {
  ShLighting L = ShLighting::Zero();
  L.row(0).setConstant(std::sqrt(4 * kPi));  // L(s) = L_0 y_0 = 1
  return L;
}

}  // namespace

// ---- closed forms --------------------------------------------------------------------------

TEST(ShadeReference, HemisphereIsTheProjectionOfTheIndicator) {
  // v_i = ∫_{s_z>0} y_i ds by quadrature here (polynomial integrand: exact).
  Rule r = hemisphere_rule([](double) { return 1.0; }, 20);
  ShVector q = ShVector::Zero();
  for (int i = 0; i < 16; ++i)
    q(i) = integrate_about(Vec3::UnitZ(), r, [i](const Vec3& s) -> Eigen::Vector3d {
             double y[16];
             sh_eval_unit(s.x(), s.y(), s.z(), y);
             return Eigen::Vector3d::Constant(y[i]);
           }).value(0);
  EXPECT_LT((unoccluded_hemisphere_sh() - q).cwiseAbs().maxCoeff(), 1e-13);
  EXPECT_LT((unoccluded_hemisphere_sh() - hemisphere_closed_form()).cwiseAbs().maxCoeff(), 1e-15);
  // The lobe form has the same SH (h_l0 = g_l for an axis +z).
  EXPECT_LT((zh_to_sh(unoccluded_hemisphere_lobe()) - q).cwiseAbs().maxCoeff(), 1e-13);
}

TEST(ShadeReference, FullVisibilityUnderConstantLightShadesToOne) {
  // One lobe with g = (√(4π), 0, 0, 0): h_00 = g_0, so v = √(4π) e_0 (h ≡ 1); L ≡ 1.
  // Then shade = ∫ ρ = 1 for every normalised kernel (M[0][0] = 1/(4π)).
  std::mt19937 rng(7);
  const ShLighting L = constant_one();
  const double kernel_norm = 2 * kPi * (1 - std::exp(-32.0)) / 16;  // ∫ exp(16(z-1)) ds
  std::vector<Brdf> brdfs = {phong_brdf(0.5), phong_brdf(1),  phong_brdf(8),
                             phong_brdf(32),  phong_brdf(128), diffuse_brdf(),
                             kernel_brdf(kernel_operator([&](double z) { return std::exp(16 * (z - 1)) / kernel_norm; },
                                                         KernelDomain::kSphere),
                                         BrdfAxis::kReflection, "exp16")};
  for (int trial = 0; trial < 5; ++trial) {
    const Scene s = random_scene(rng);
    const ZhLobe full{random_unit(rng), Eigen::Vector4d(std::sqrt(4 * kPi), 0, 0, 0)};
    const std::vector<ZhLobe> lobes = {full};
    for (const Brdf& b : brdfs) {
      const Eigen::Vector3d c = shade_vertex(s.F, s.p, s.eye, lobes, L, b);
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(c(k), 1.0, 1e-6) << b.spec;
    }
    // Translucency: front = (1/π) ∫ max(0, s·n) ds = 1, back = τ (1/π) ∫ max(0, -s·n) ds = τ.
    for (double tau : {0.0, 0.5, 1.0}) {
      const VertexShade v = shade_vertex_detail(s.F, s.p, s.eye, lobes, L, translucency_brdf(tau));
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(v.front(k), 1.0, 1e-6);
        EXPECT_NEAR(v.back(k), tau, 1e-6);
        EXPECT_NEAR(v.rgb(k), 1.0 + tau, 1e-6);
      }
    }
  }
}

TEST(ShadeReference, ShadeIsNotClamped) {
  // Lighting ≡ -1 (what ringing SH can do locally) under full visibility shades to -1.
  const ZhLobe full{Vec3::UnitZ(), Eigen::Vector4d(std::sqrt(4 * kPi), 0, 0, 0)};
  const std::vector<ZhLobe> lobes = {full};
  const Eigen::Vector3d c =
      shade_vertex(Mat3::Identity(), Vec3::Zero(), Vec3(0, 0, 3), lobes, -constant_one(), phong_brdf(8));
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(c(k), -1.0, 1e-9);
}

// ---- brute-force operator path ---------------------------------------------------------------

TEST(ShadeReference, PhongMatchesWorldSpaceQuadrature) {
  std::mt19937 rng(11);
  double worst = 0;
  for (int trial = 0; trial < 6; ++trial) {
    const Scene s = random_scene(rng);
    const Vec3 r = reflection(s);
    for (double alpha : {0.0, 0.5, 1.0, 8.0, 32.0, 128.0}) {
      const VertexShade v = shade_vertex_detail(s.F, s.p, s.eye, s.lobes, s.L, phong_brdf(alpha));
      const Integral want = brute_force(s, r, phong_rule(alpha));
      expect_close(v.rgb, want, 1e-9, "phong " + std::to_string(alpha));
      EXPECT_LT((v.axis - r.normalized()).norm(), 1e-12);
      EXPECT_LT((v.to_lobe_frame * r.normalized() - Vec3::UnitZ()).norm(), 1e-12);
      worst = std::max(worst, (v.rgb - want.value).cwiseAbs().maxCoeff() / want.magnitude);
    }
  }
  std::printf("phong: worst |shade - quadrature| / ∫ρ|hL| = %.3g\n", worst);
}

TEST(ShadeReference, DiffuseMatchesWorldSpaceQuadrature) {
  std::mt19937 rng(12);
  const Rule rule = hemisphere_rule([](double z) { return z / kPi; }, 40);
  for (int trial = 0; trial < 8; ++trial) {
    Scene s = random_scene(rng);
    const Eigen::Vector3d c = shade_vertex(s.F, s.p, s.eye, s.lobes, s.L, diffuse_brdf());
    expect_close(c, brute_force(s, s.F.col(2), rule), 1e-10, "diffuse");
    // No view dependence: another eye gives the same shade.
    const Eigen::Vector3d c2 = shade_vertex(s.F, s.p, s.eye + Vec3(3, -1, 2), s.lobes, s.L, diffuse_brdf());
    EXPECT_LT((c - c2).cwiseAbs().maxCoeff(), 1e-13);
  }
}

TEST(ShadeReference, KernelOperatorMatchesWorldSpaceQuadrature) {
  // ρ ∝ exp(16(z-1)) on the whole sphere, about r and about n.
  const auto rho = [](double z) { return 0.4 * std::exp(16 * (z - 1)); };
  const BrdfOperator op = kernel_operator(rho, KernelDomain::kSphere, 64);
  const Rule rule = sphere_rule(rho);
  std::mt19937 rng(13);
  for (int trial = 0; trial < 6; ++trial) {
    const Scene s = random_scene(rng);
    expect_close(shade_vertex(s.F, s.p, s.eye, s.lobes, s.L, kernel_brdf(op, BrdfAxis::kReflection)),
                 brute_force(s, reflection(s), rule), 1e-10, "kernel about r");
    expect_close(shade_vertex(s.F, s.p, s.eye, s.lobes, s.L, kernel_brdf(op, BrdfAxis::kNormal)),
                 brute_force(s, s.F.col(2), rule), 1e-10, "kernel about n");
  }
}

TEST(ShadeReference, KernelTableFileMatchesQuadratureOfItsInterpolant) {
  // 5 samples on the hemisphere; the interpolant is linear on 4 segments (integrated here
  // per segment, 8 Gauss nodes: exact for linear × degree 6).
  const std::vector<double> values = {0.05, 0.02, 0.1, 0.3, 0.9};
  const std::string path = test::temp_dir() + "/kernel:with_colon.txt";  // ':' in FILE is allowed
  {
    std::ofstream f(path);
    f << "# test kernel\ndomain hemisphere\n";
    for (double v : values) f << v << "\n";
  }
  const auto interp = [&](double z) {
    const double x = z * 4;
    const int k = std::min(3, int(x));
    return values[k] + (x - k) * (values[k + 1] - values[k]);
  };
  Rule rule;
  for (int k = 0; k < 4; ++k) {
    std::vector<double> x, w;
    gauss_legendre(8, k / 4.0, (k + 1) / 4.0, x, w);
    for (int i = 0; i < 8; ++i) {
      rule.z.push_back(x[i]);
      rule.w.push_back(w[i] * interp(x[i]));
    }
  }
  const Brdf about_n = parse_brdf("kernel:" + path + ":normal");
  const Brdf about_r = parse_brdf("kernel:" + path);
  EXPECT_EQ(about_n.axis, BrdfAxis::kNormal);
  EXPECT_EQ(about_r.axis, BrdfAxis::kReflection);
  EXPECT_EQ(parse_brdf("kernel:" + path + ":reflection").axis, BrdfAxis::kReflection);
  EXPECT_EQ(parse_brdf(about_n.spec).axis, BrdfAxis::kNormal);  // spec round-trips
  // ∫ρ ds = 2π × trapezoid sum.
  double trap = 0;
  for (int k = 0; k < 4; ++k) trap += 0.25 * (values[k] + values[k + 1]) / 2;
  EXPECT_NEAR(about_n.kernel_integral, 2 * kPi * trap, 1e-12);
  std::mt19937 rng(14);
  for (int trial = 0; trial < 4; ++trial) {
    const Scene s = random_scene(rng);
    expect_close(shade_vertex(s.F, s.p, s.eye, s.lobes, s.L, about_n), brute_force(s, s.F.col(2), rule), 1e-10,
                 "table about n");
    expect_close(shade_vertex(s.F, s.p, s.eye, s.lobes, s.L, about_r), brute_force(s, reflection(s), rule), 1e-10,
                 "table about r");
  }
}

TEST(ShadeReference, TranslucencyMatchesWorldSpaceQuadrature) {
  // §6: (1/π) ∫ L h max(0, s·n) ds + τ (1/π) ∫ L max(0, -s·n) ds.
  const Rule rule = hemisphere_rule([](double z) { return z / kPi; }, 40);
  std::mt19937 rng(15);
  for (int trial = 0; trial < 6; ++trial) {
    const Scene s = random_scene(rng);
    const Vec3 n = s.F.col(2);
    const Integral front = brute_force(s, n, rule);
    const Integral back = integrate_about(-n, rule, [&](const Vec3& d) -> Eigen::Vector3d { return eval_L(s.L, d); });
    for (double tau : {0.0, 0.3, 1.0}) {
      const VertexShade v = shade_vertex_detail(s.F, s.p, s.eye, s.lobes, s.L, translucency_brdf(tau));
      expect_close(v.front, front, 1e-10, "front");
      Integral want_back = back;
      want_back.value *= tau;
      expect_close(v.back, want_back, 1e-10, "back");
      Integral total = front;
      total.value += tau * back.value;
      expect_close(v.rgb, total, 1e-10, "total");
    }
  }
}

TEST(ShadeReference, ReflectionOppositeTheNormalIsHandled) {
  // ω_o = -n gives r = -n, r_local = -z: where the minimal rotation to +z degenerates.
  std::mt19937 rng(16);
  for (int trial = 0; trial < 4; ++trial) {
    Scene s = random_scene(rng);
    const Vec3 n = s.F.col(2);
    for (double eps : {0.0, 1e-9, 1e-5, 0.3}) {
      Vec3 e1, e2;
      perpendiculars(n, e1, e2);
      s.eye = s.p + 3.0 * (-n + eps * e1).normalized();
      const Eigen::Vector3d c = shade_vertex(s.F, s.p, s.eye, s.lobes, s.L, phong_brdf(8));
      expect_close(c, brute_force(s, reflection(s), phong_rule(8)), 1e-9, "r near -n");
    }
  }
}

TEST(ShadeReference, TwistAboutTheAxisDoesNotMatter) {
  // D(R_z(φ)) M D(R_z(φ))ᵀ = M: composing R_r with a rotation about z leaves the shade.
  std::mt19937 rng(17);
  const BrdfOperator op = kernel_operator([](double z) { return std::exp(4 * z); }, KernelDomain::kSphere);
  const std::vector<Brdf> brdfs = {phong_brdf(0.5), phong_brdf(32), diffuse_brdf(), translucency_brdf(0.5),
                                   kernel_brdf(op, BrdfAxis::kReflection), kernel_brdf(op, BrdfAxis::kNormal)};
  for (int trial = 0; trial < 5; ++trial) {
    const Scene s = random_scene(rng);
    for (const Brdf& b : brdfs) {
      const VertexShade v0 = shade_vertex_detail(s.F, s.p, s.eye, s.lobes, s.L, b, 0.0);
      for (double twist : {0.7, 2.1, -1.3}) {
        const VertexShade v1 = shade_vertex_detail(s.F, s.p, s.eye, s.lobes, s.L, b, twist);
        EXPECT_LT((v0.rgb - v1.rgb).cwiseAbs().maxCoeff(), 1e-12 * (1 + v0.rgb.norm())) << b.spec;
        // ... while the intermediate SH really did change (the test can fail).
        EXPECT_GT((v0.v - v1.v).norm(), 1e-3 * v0.v.norm()) << b.spec;
      }
    }
  }
}

// ---- the mesh path: procedural tube through a hand-built model -----------------------------

namespace {

struct TubeModel {
  Tube tube;
  PoseModel model;
  std::vector<std::vector<ZhLobe>> lobes;  // per vertex, decoded here from the stored floats
};

// Two lobes per vertex (kHemisphereXY, d = 11: [a_x a_y g0 g1 g2 g3][a_x a_y g1 g2 g3]);
// every vertex uses only the constant feature (the last one), whose coefficient row is the
// lobe parameters themselves.
TubeModel make_tube_model() {
  TubeModel t;
  t.tube = make_bending_tube({.segments = 12, .rings = 9});
  PoseModel& m = t.model;
  m.character = t.tube.character;
  m.feature_spec = {moving_joints(m.character), FeatureEncoding::axis_angle};
  m.lobes = 2;
  m.encoding = ZhAxisEncoding::kHemisphereXY;
  m.params_per_vertex = 11;
  const std::size_t nv = m.vertex_count();
  const auto constant = static_cast<std::uint16_t>(m.feature_count() - 1);
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> U(-1, 1);
  for (std::size_t p = 0; p < nv; ++p) {
    m.feature_offsets.push_back(static_cast<std::uint32_t>(p));
    m.feature_index.push_back(constant);
    std::vector<ZhLobe> lobes;
    for (int x = 0; x < 2; ++x) {
      Vec3 a = random_unit(rng);
      if (a.z() < 0.05) a = Vec3(a.x(), a.y(), 0.05 + std::abs(a.z())).normalized();
      const float ax = float(a.x()), ay = float(a.y());
      m.coefficients.push_back(ax);
      m.coefficients.push_back(ay);
      ZhLobe lobe;
      lobe.axis = Vec3(ax, ay, std::sqrt(1.0 - double(ax) * ax - double(ay) * ay));
      for (int l = (x == 0 ? 0 : 1); l < 4; ++l) {
        const float g = float(l == 0 ? 1.5 + 0.5 * U(rng) : U(rng));
        m.coefficients.push_back(g);
        lobe.g(l) = g;
      }
      lobes.push_back(lobe);
    }
    t.lobes.push_back(lobes);
  }
  m.feature_offsets.push_back(static_cast<std::uint32_t>(nv));
  return t;
}

using test::random_lighting;

}  // namespace

TEST(ShadeReference, TubeMatchesPerVertexQuadrature) {
  const TubeModel tm = make_tube_model();
  const Character& c = tm.model.character;
  const Pose pose = sample_clip(c, c.clip("bend"), 0.6);
  // Frames from the double-precision reference skinning (not the float Skinner).
  const SkinnedMeshD sk = skin_reference(c, pose_skinning_matrices(c, pose));

  ShadeInput in;
  in.model = &tm.model;
  in.pose = pose;
  in.lighting = random_lighting(5);
  in.camera.eye = Vec3(0.7, -2.5, 1.4);

  struct Case {
    Brdf brdf;
    bool shadows;
  };
  const std::vector<Case> cases = {{phong_brdf(8), true}, {diffuse_brdf(), true}, {translucency_brdf(0.5), true},
                                   {phong_brdf(8), false}, {translucency_brdf(0.5), false}};
  for (const Case& cs : cases) {
    in.brdf = cs.brdf;
    in.shadows = cs.shadows;
    const std::vector<Eigen::Vector3f> got = shade_reference(in);
    ASSERT_EQ(got.size(), c.vertex_count());
    double worst = 0;
    for (std::size_t p = 0; p < got.size(); ++p) {
      Scene s;
      s.F.col(0) = sk.tangents[p];
      s.F.col(1) = sk.bitangents[p];
      s.F.col(2) = sk.normals[p];
      s.p = sk.positions[p];
      s.eye = in.camera.eye;
      s.L = in.lighting;
      const Vec3 n = s.F.col(2);
      const ShVector hemi = hemisphere_closed_form();
      const auto vis = [&](const Vec3& d) -> double {
        const Vec3 local = s.F.transpose() * d;
        return cs.shadows ? eval_h(tm.lobes[p], local) : eval_sh(hemi, local);
      };
      Integral want;
      if (cs.brdf.mode == BrdfMode::kPhong) {
        want = integrate_about(reflection(s), phong_rule(8, 40), [&](const Vec3& d) -> Eigen::Vector3d { return vis(d) * eval_L(s.L, d); });
      } else {
        const Rule rule = hemisphere_rule([](double z) { return z / kPi; }, 40);
        want = integrate_about(n, rule, [&](const Vec3& d) -> Eigen::Vector3d { return vis(d) * eval_L(s.L, d); });
        if (cs.brdf.mode == BrdfMode::kTranslucency) {
          const Integral back = integrate_about(-n, rule, [&](const Vec3& d) -> Eigen::Vector3d { return eval_L(s.L, d); });
          want.value += 0.5 * back.value;
          want.magnitude += 0.5 * back.magnitude;
        }
      }
      ASSERT_TRUE(got[p].allFinite()) << p;
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(got[p](k), want.value(k), 2e-5 * want.magnitude) << cs.brdf.spec << " v" << p;
      worst = std::max(worst, (got[p].cast<double>() - want.value).cwiseAbs().maxCoeff() / want.magnitude);
    }
    std::printf("tube %s shadows=%d: worst relative error %.3g\n", cs.brdf.spec.c_str(), int(cs.shadows), worst);
  }
}

TEST(ShadeReference, ShadowsOffEqualsHemisphereVisibility) {
  // With shadows off, the mesh path equals shading every vertex with the hemisphere lobe.
  const TubeModel tm = make_tube_model();
  const Character& c = tm.model.character;
  const Pose pose = sample_clip(c, c.clip("bend"), 0.3);
  SkinnedMesh mesh;
  Skinner(c).skin_pose(pose, mesh);
  const ShLighting L = random_lighting(6);
  const Vec3 eye(-1.5, 2.0, 0.8);
  for (const Brdf& b : {phong_brdf(16), diffuse_brdf(), translucency_brdf(0.25)}) {
    const std::vector<Eigen::Vector3f> off = shade_mesh_reference(mesh, {}, 2, L, eye, b, false);
    const std::vector<ZhLobe> hemi = {unoccluded_hemisphere_lobe()};
    for (std::size_t p = 0; p < mesh.count; ++p) {
      const Eigen::Vector3d want =
          shade_vertex(mesh.frame(p).cast<double>(), mesh.position(p).cast<double>(), eye, hemi, L, b);
      EXPECT_LT((off[p].cast<double>() - want).cwiseAbs().maxCoeff(), 1e-5 * (1 + want.norm())) << p;
    }
  }
}

TEST(ShadeReference, FeaturesOverrideDrivesTheLobes) {
  // A model whose lobe g_0 depends on feature 0 (the bend joint's x rotation) only, to check
  // that step 1 uses features·X: a vertex with full-sphere visibility g_0 = √(4π)·f_0 under
  // constant light shades to f_0 (hand computation).
  TubeModel tm = make_tube_model();
  PoseModel& m = tm.model;
  const std::size_t nv = m.vertex_count();
  m.feature_offsets.clear();
  m.feature_index.clear();
  m.coefficients.clear();
  for (std::size_t p = 0; p < nv; ++p) {
    m.feature_offsets.push_back(static_cast<std::uint32_t>(p));
    m.feature_index.push_back(0);
    const float row[11] = {0, 0, float(std::sqrt(4 * kPi)), 0, 0, 0, 0, 0, 0, 0, 0};
    m.coefficients.insert(m.coefficients.end(), row, row + 11);
  }
  m.feature_offsets.push_back(static_cast<std::uint32_t>(nv));
  ShadeInput in;
  in.model = &m;
  in.lighting = constant_one();
  in.brdf = diffuse_brdf();
  in.features = {0.37, 0.0, 0.0, 1.0};
  for (const Eigen::Vector3f& s : shade_reference(in))
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(s(k), 0.37, 1e-6);
}

// ---- SH visibility (SH-target models, METHOD.md §4 last bullet) -----------------------------

namespace {

// A random SH visibility of plausible shape: the hemisphere's coefficients, perturbed.
ShVector random_sh_visibility(std::mt19937& rng) {
  std::uniform_real_distribution<double> U(-1, 1);
  ShVector v = hemisphere_closed_form();
  for (int i = 0; i < 16; ++i) v(i) = v(i) * (0.6 + 0.3 * U(rng)) + 0.4 * U(rng);
  return v;
}

// ∫ ρ(s·axis) ṽ(Fᵀ s) L̃(s) ds, ṽ and L̃ the order-4 reconstructions (sh_eval_unit, written here).
Integral brute_force_sh(const Scene& s, const ShVector& v, const Vec3& axis, const Rule& rule) {
  return integrate_about(axis, rule, [&](const Vec3& d) -> Eigen::Vector3d {
    return eval_sh(v, s.F.transpose() * d) * eval_L(s.L, d);
  });
}

}  // namespace

// The SH primitive (v* = D(R) v, t = M v*, t · D(Q) L) against direct world-space quadrature, for
// every mode: Phong about r at several α (the rotation R_r matters), diffuse and a kernel about n
// (R = I), a sphere kernel about r, translucency's front and back.
TEST(ShadeReference, ShVisibilityMatchesWorldSpaceQuadrature) {
  std::mt19937 rng(31);
  const auto rho = [](double z) { return 0.4 * std::exp(8 * (z - 1)); };
  const BrdfOperator op = kernel_operator(rho, KernelDomain::kSphere, 64);
  const Rule diffuse_rule = hemisphere_rule([](double z) { return z / kPi; }, 40);
  double worst = 0;
  for (int trial = 0; trial < 6; ++trial) {
    const Scene s = random_scene(rng);
    const ShVector v = random_sh_visibility(rng);
    const Vec3 r = reflection(s), n = s.F.col(2);
    const auto check = [&](const Eigen::Vector3d& got, const Integral& want, const std::string& what) {
      expect_close(got, want, 1e-9, what);
      worst = std::max(worst, (got - want.value).cwiseAbs().maxCoeff() / std::max(1.0, want.magnitude));
    };
    for (double alpha : {0.0, 1.0, 8.0, 32.0, 128.0})
      check(shade_vertex_sh(s.F, s.p, s.eye, v, s.L, phong_brdf(alpha)), brute_force_sh(s, v, r, phong_rule(alpha)),
            "phong " + std::to_string(alpha));
    check(shade_vertex_sh(s.F, s.p, s.eye, v, s.L, diffuse_brdf()), brute_force_sh(s, v, n, diffuse_rule), "diffuse");
    check(shade_vertex_sh(s.F, s.p, s.eye, v, s.L, kernel_brdf(op, BrdfAxis::kReflection)),
          brute_force_sh(s, v, r, sphere_rule(rho)), "kernel about r");
    check(shade_vertex_sh(s.F, s.p, s.eye, v, s.L, kernel_brdf(op, BrdfAxis::kNormal)),
          brute_force_sh(s, v, n, sphere_rule(rho)), "kernel about n");
    const VertexShade t = shade_vertex_sh_detail(s.F, s.p, s.eye, v, s.L, translucency_brdf(0.4));
    Integral back = integrate_about(-n, diffuse_rule, [&](const Vec3& d) -> Eigen::Vector3d { return eval_L(s.L, d); });
    back.value *= 0.4;
    check(t.front, brute_force_sh(s, v, n, diffuse_rule), "translucency front");
    check(t.back, back, "translucency back");
  }
  std::printf("SH visibility: worst |shade - quadrature| / max(1, ∫ρ|vL|) = %.3g\n", worst);
}

// Near r = -n (the minimal rotation to +z degenerates) and under a twist about the axis.
TEST(ShadeReference, ShVisibilityNearMinusZAndUnderTwist) {
  std::mt19937 rng(32);
  for (int trial = 0; trial < 4; ++trial) {
    Scene s = random_scene(rng);
    const ShVector v = random_sh_visibility(rng);
    const Vec3 n = s.F.col(2);
    for (double eps : {0.0, 1e-9, 1e-5, 0.3}) {
      Vec3 e1, e2;
      perpendiculars(n, e1, e2);
      s.eye = s.p + 3.0 * (-n + eps * e1).normalized();
      expect_close(shade_vertex_sh(s.F, s.p, s.eye, v, s.L, phong_brdf(8)),
                   brute_force_sh(s, v, reflection(s), phong_rule(8)), 1e-9, "r near -n");
    }
    const VertexShade v0 = shade_vertex_sh_detail(s.F, s.p, s.eye, v, s.L, phong_brdf(20));
    const VertexShade v1 = shade_vertex_sh_detail(s.F, s.p, s.eye, v, s.L, phong_brdf(20), 1.1);
    EXPECT_LT((v0.rgb - v1.rgb).cwiseAbs().maxCoeff(), 1e-12 * (1 + v0.rgb.norm()));
    EXPECT_GT((v0.v - v1.v).norm(), 1e-3 * v0.v.norm());  // v* really did turn
  }
}

// Lobes shaded as lobes (their axes rotated, zh_to_sh) and as their SH (rotated by sh_rotation):
// two independent step 3s, one shade.
TEST(ShadeReference, ShOfLobesShadesLikeTheLobes) {
  std::mt19937 rng(33);
  for (int trial = 0; trial < 5; ++trial) {
    const Scene s = random_scene(rng);
    ShVector v = ShVector::Zero();
    for (const ZhLobe& lobe : s.lobes) v += zh_to_sh(lobe);
    for (const Brdf& b : {phong_brdf(12), diffuse_brdf(), translucency_brdf(0.5)}) {
      const Eigen::Vector3d a = shade_vertex(s.F, s.p, s.eye, s.lobes, s.L, b);
      const Eigen::Vector3d c = shade_vertex_sh(s.F, s.p, s.eye, v, s.L, b);
      EXPECT_LT((a - c).cwiseAbs().maxCoeff(), 1e-12 * (1 + a.norm())) << b.spec;
    }
  }
}

// The mesh path of SH models: a lobe model's SH (PoseModel::synthesize_sh) through
// shade_sh_mesh_reference equals shade_reference of the lobe model; an SH-target model goes
// through it in shade_reference; shadows off is the hemisphere either way.
TEST(ShadeReference, ShMeshPathMatchesLobeMeshPath) {
  const TubeModel tm = make_tube_model();
  const Character& c = tm.model.character;
  ShadeInput in;
  in.model = &tm.model;
  in.pose = sample_clip(c, c.clip("bend"), 0.45);
  in.lighting = random_lighting(8);
  in.camera.eye = Vec3(0.4, -2.5, 1.1);
  SkinnedMesh mesh;
  Skinner(c).skin_pose(in.pose, mesh);
  std::vector<float> sh;
  tm.model.synthesize_sh(pose_features(c, tm.model.feature_spec, in.pose), sh);
  PoseModel sh_model = tm.model;  // the same visibility as an SH-target model (constant row = SH)
  sh_model.target = ModelTarget::sh;
  sh_model.lobes = 0;
  sh_model.params_per_vertex = kShCoeffs;
  sh_model.coefficients = sh;
  sh_model.validate("sh model");
  for (const Brdf& b : {phong_brdf(16), diffuse_brdf(), translucency_brdf(0.3)})
    for (bool shadows : {true, false}) {
      in.brdf = b;
      in.shadows = shadows;
      in.model = &tm.model;
      const std::vector<Eigen::Vector3f> want = shade_reference(in);
      const std::vector<Eigen::Vector3f> got = shade_sh_mesh_reference(mesh, sh, in.lighting, in.camera.eye, b, shadows);
      in.model = &sh_model;
      const std::vector<Eigen::Vector3f> via_model = shade_reference(in);
      for (std::size_t p = 0; p < mesh.count; ++p) {
        EXPECT_LT((got[p] - want[p]).cwiseAbs().maxCoeff(), 1e-5f * (1 + want[p].norm())) << b.spec << " " << p;
        EXPECT_EQ(via_model[p], got[p]) << b.spec << " " << p;
      }
    }
}

TEST(ShadeReference, ShBadInputsThrow) {
  std::mt19937 rng(34);
  const Scene s = random_scene(rng);
  ShVector v = random_sh_visibility(rng);
  v(5) = std::nan("");
  EXPECT_NE(expect_error([&] { shade_vertex_sh(s.F, s.p, s.eye, v, s.L, diffuse_brdf()); }).find("not finite"),
            std::string::npos);
  const TubeModel tm = make_tube_model();
  SkinnedMesh mesh;
  Skinner(tm.model.character).skin_pose(rest_pose(tm.model.character), mesh);
  const std::vector<float> short_sh(mesh.count * kShCoeffs - 1, 0.0f);
  EXPECT_NE(expect_error([&] { shade_sh_mesh_reference(mesh, short_sh, s.L, s.eye, diffuse_brdf()); }).find("SH values"),
            std::string::npos);
  std::vector<float> bad(mesh.count * kShCoeffs, 0.0f);
  bad[7 * kShCoeffs + 3] = INFINITY;
  EXPECT_NE(expect_error([&] { shade_sh_mesh_reference(mesh, bad, s.L, s.eye, diffuse_brdf()); }).find("vertex 7"),
            std::string::npos);
}

// ---- parsing and errors ---------------------------------------------------------------------

TEST(ShadeReference, ParseBrdfForms) {
  const Brdf p = parse_brdf("phong:32");
  EXPECT_EQ(p.mode, BrdfMode::kPhong);
  EXPECT_EQ(p.axis, BrdfAxis::kReflection);
  EXPECT_EQ(p.alpha, 32);
  // Hand-checkable entries of M_α (docs/brdf.md): M[0][0] = 1/(4π), M[2][2] = 3(α+1)/(4π(α+3)).
  EXPECT_NEAR(p.op(0, 0), 1 / (4 * kPi), 1e-14);
  EXPECT_NEAR(p.op(2, 2), 3 * 33.0 / (4 * kPi * 35), 1e-14);
  EXPECT_EQ(parse_brdf("phong:0.5").alpha, 0.5);
  EXPECT_EQ(parse_brdf("phong:1e1").alpha, 10);
  EXPECT_EQ(parse_brdf("phong:+2").alpha, 2);
  EXPECT_EQ(parse_brdf(p.spec).alpha, 32);

  const Brdf d = parse_brdf("diffuse");
  EXPECT_EQ(d.mode, BrdfMode::kDiffuse);
  EXPECT_EQ(d.axis, BrdfAxis::kNormal);
  EXPECT_NEAR(d.op(2, 2), 3 * 2.0 / (4 * kPi * 4), 1e-14);

  const Brdf t = parse_brdf("translucency:0.25");
  EXPECT_EQ(t.mode, BrdfMode::kTranslucency);
  EXPECT_EQ(t.tau, 0.25);
  EXPECT_EQ(parse_brdf("translucency").tau, 0.5);
  EXPECT_EQ(parse_brdf(t.spec).tau, 0.25);
  // back = M_1 √(4π) e_0 = the SH of max(0, z)/π, by hand: ∫ (z/π) y_0 = y_0 = 1/(2√π),
  // ∫ (z/π) K z = (2π/π) K ∫_0^1 z² dz = 2K/3 with K = 0.4886..., and 0 for m != 0.
  EXPECT_NEAR(t.back(0), 0.5 / std::sqrt(kPi), 1e-14);
  EXPECT_NEAR(t.back(2), 2 * 0.48860251190291992 / 3, 1e-14);
  EXPECT_NEAR(t.back(1), 0.0, 1e-15);
}

TEST(ShadeReference, ParseBrdfErrors) {
  const std::vector<std::string> bad = {"phong:-1", "phong:nan", "phong:inf", "phong:", "phong", "phong:1x",
                                        "phong:1e999", "phong: 2", "blinn:3", "", ":3", "diffuse:1", "Diffuse",
                                        "translucency:1.5", "translucency:-0.1", "translucency:abc",
                                        "translucency:", "kernel:", "kernel", "kernel::normal"};
  for (const std::string& s : bad) {
    const std::string e = expect_error([&] { parse_brdf(s); });
    EXPECT_NE(e.find("brdf '" + s + "'"), std::string::npos) << e;
  }
  const std::string missing = "/nonexistent/kernel.txt";
  EXPECT_NE(expect_error([&] { parse_brdf("kernel:" + missing); }).find(missing), std::string::npos);
  expect_error([] { phong_brdf(-0.1); });
  expect_error([] { phong_brdf(std::nan("")); });
  expect_error([] { translucency_brdf(1.01); });
  expect_error([] { translucency_brdf(-1e-9); });
}

TEST(ShadeReference, BadInputsThrow) {
  std::mt19937 rng(31);
  const Scene s = random_scene(rng);
  const Brdf phong = phong_brdf(8);
  // Per-vertex primitive.
  expect_error([&] { shade_vertex(2.0 * s.F, s.p, s.eye, s.lobes, s.L, phong); });  // not orthonormal
  Mat3 left = s.F;
  left.col(1) *= -1;
  expect_error([&] { shade_vertex(left, s.p, s.eye, s.lobes, s.L, phong); });  // left-handed
  Mat3 nan_frame = s.F;
  nan_frame(0, 0) = std::nan("");
  expect_error([&] { shade_vertex(nan_frame, s.p, s.eye, s.lobes, s.L, phong); });
  ShLighting nan_light = s.L;
  nan_light(5, 1) = std::nan("");
  expect_error([&] { shade_vertex(s.F, s.p, s.eye, s.lobes, nan_light, phong); });
  std::vector<ZhLobe> zero_axis = s.lobes;
  zero_axis[1].axis = Vec3::Zero();
  expect_error([&] { shade_vertex(s.F, s.p, s.eye, zero_axis, s.L, phong); });
  std::vector<ZhLobe> nan_g = s.lobes;
  nan_g[0].g(2) = std::nan("");
  expect_error([&] { shade_vertex(s.F, s.p, s.eye, nan_g, s.L, phong); });
  expect_error([&] { shade_vertex(s.F, s.p, s.p, s.lobes, s.L, phong); });  // eye on the vertex
  EXPECT_NO_THROW(shade_vertex(s.F, s.p, s.p, s.lobes, s.L, diffuse_brdf()));  // no view used
  expect_error([&] { shade_vertex(s.F, s.p, Vec3(std::nan(""), 0, 0), s.lobes, s.L, phong); });

  // Whole mesh.
  const TubeModel tm = make_tube_model();
  ShadeInput in;
  in.model = &tm.model;
  in.lighting = random_lighting(3);
  in.brdf = phong;
  EXPECT_NO_THROW(shade_reference(in));  // rest pose, features from the pose
  {
    ShadeInput b = in;
    b.model = nullptr;
    expect_error([&] { shade_reference(b); });
  }
  {
    ShadeInput b = in;
    b.features = {0, 0, 1};  // 3 instead of 4
    expect_error([&] { shade_reference(b); });
    b.features = {0, std::nan(""), 0, 1};
    expect_error([&] { shade_reference(b); });
  }
  {
    ShadeInput b = in;
    b.pose = rest_pose(tm.model.character);
    b.pose.pop_back();
    expect_error([&] { shade_reference(b); });
    b.pose = rest_pose(tm.model.character);
    b.pose[1].translation.x() = std::nan("");
    expect_error([&] { shade_reference(b); });
  }
  {
    ShadeInput b = in;
    b.lighting(0, 0) = std::numeric_limits<double>::infinity();
    expect_error([&] { shade_reference(b); });
    b = in;
    b.camera.eye = Vec3(0, std::nan(""), 0);
    expect_error([&] { shade_reference(b); });
  }
  {
    PoseModel broken = tm.model;
    broken.coefficients.pop_back();
    ShadeInput b = in;
    b.model = &broken;
    expect_error([&] { shade_reference(b); });
  }
  {
    SkinnedMesh mesh;
    Skinner(tm.model.character).skin_pose(rest_pose(tm.model.character), mesh);
    std::vector<ZhLobeF> lobes(mesh.count * 2 - 1);
    expect_error([&] { shade_mesh_reference(mesh, lobes, 2, in.lighting, in.camera.eye, phong, true); });
    const Vec3 on_vertex = mesh.position(3).cast<double>();  // the eye exactly on vertex 3
    EXPECT_NE(expect_error([&] { shade_mesh_reference(mesh, {}, 2, in.lighting, on_vertex, phong, false); })
                  .find("vertex 3"),
              std::string::npos);
  }
}
