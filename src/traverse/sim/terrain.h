// Procedural Mars-analogue terrain: polygonal patterned ground with troughs,
// rocks, roughness and a millimetre-detailed albedo (kPolygons), or flat
// paved ground (kFlat). A deterministic function of TerrainOptions (and its
// seed) everywhere: no file, no global state; the same options give the same
// surface on every machine and for every thread count.
//
//   TerrainOptions options;                 // kPolygons over x ∈ [-20, 400], y ∈ [-40, 40]
//   options.seed = 7;
//   Terrain terrain(options);               // throws traverse::Error on bad options
//   double z = terrain.Height(12.0, -3.0);  // visible surface [m]
//   std::optional<double> t = terrain.IntersectRay(origin, dir, 200.0);
//   std::vector<Rock> near = terrain.RocksNear(12.0, -3.0, 2.0);
//
// The model (site frame, z up, metres)
//   SmoothHeight = U(x, y) − T(x, y)
//     U: gentle undulation (fBm, tens of metres) plus low hummocks (fBm, metres).
//     T: polygon troughs. Sites on a jittered lattice define Voronoi cells
//        (polygon_size_m across); every cell edge e carries a trough of depth
//        d_e and full width w_e with the C¹ cross-section
//          v_e(p) = d_e (1 − s)²,  s = (2 dist(p, e) / w_e)²  for s < 1, else 0
//        (half-depth full width 0.54 w_e), d_e capped so that the steepest
//        side slope, 3.08 d_e / w_e, stays within trough_max_side_slope_deg
//        (20° by default: the shallow, wide troughs of real polygon terrain;
//        TerrainRelief::kRough lifts the cap). Where troughs meet, T = (Σ v_e⁶)^(1/6),
//        a smooth maximum (at most 12 % deeper than the deepest trough).
//   Height = SmoothHeight + N(x, y) + Σ_k R_k(x, y)
//     N: fine roughness (fBm, roughness_wavelength_m and finer, millimetres).
//     R_k: rocks. Centres form a Poisson process; equivalent diameters D follow
//        a truncated power law, N(> D) ∝ D^−b between rock_diameter_min_m and
//        rock_diameter_max_m; overlapping candidates are thinned locally (of
//        two overlapping candidates the smaller is dropped), and the candidate
//        density is set so that the *realised* cover matches
//        rock_cover_fraction. A rock is an elliptical plateau-to-dome
//          R_k = h P_m(s) (1 + τ·(q_x/a, q_y/b)) [+ a smaller dome on top],
//          s = (q_x/a)² + (q_y/b)², P_m(s) = (1 − s^m)², m ∈ {1, 1.5, 2, 3}
//        (m >= 2 only for D >= 6 cm, m = 3 only for D >= 15 cm),
//        with q the point in the rock's axes: C¹ where it meets the ground, so
//        slopes and curvatures are bounded. Rocks are sampled per 1 m cell from
//        a hash, so any region's rocks can be generated locally.
//   Albedo: multi-scale fBm patches, darker fines in troughs, three layers of
//     cellular "gravel" (3 cm, 1 cm, 4 mm), fine fBm, and per-rock albedo with
//     its own texture; continuous in (x, y).
//   kFlat: Height = flat_height_m + micro-relief (≤ 1 mm peak to peak); albedo
//     of pavement: aggregate (cellular, 1.2 cm and 4 mm), patches and stains
//     (fBm from 1.5 m to 1 cm), hairline cracks, optional slab joints.
//
// Ray casting (IntersectRay, Occluded) is exact to the model: it returns the
// first root of f(t) = z(t) − Height(x(t), y(t)) to |f| <= 1e-9 m, never
// stepping over a root (Terrain.IntersectRayAgreesWithBruteForce checks it
// against a 0.25 mm march). Every component has guaranteed bounds on value,
// slope and curvature (noise.h, and the closed forms of P_m and v_e). They
// are collected per 16 m block (at construction), per 2 m tile (a cheap
// tangent-plane bound from the undulation and the large rocks only, so rays
// passing over a tile never build it) and per 25 cm bin of a tile (built
// lazily and thread-safely on first use; content independent of the thread
// that builds it: bounding planes of the rock-free ground, slope/curvature
// bounds, the rocks touching the bin; where troughs reach a bin, its plane
// is raised by the excess of the smooth part over it, bounded on 4 × 4
// sub-cells, and the trough slope/curvature bounds are taken over the
// distances to each trough the bin can have, since the curvature term over
// a whole bin is decimetres). The ray walks blocks, tiles and bins
// (Amanatides & Woo, "A fast voxel traversal algorithm", Eurographics 1987)
// and skips every cell it passes above. In a tile it marches the rock-free
// ground over the runs of bins where the ray is below the bins' bounding
// planes (so a shadow ray leaving the ground, or a ray passing over a bump,
// stops marching as soon as it is above them), then each rock whose bounding
// circle it crosses low enough
// (kept rocks' circles do not overlap, so there Height = ground + R_k); the
// earliest root wins. Each march takes certified steps from above the surface:
// with f > 0, slope f′ and |f″| <= M, no root lies closer than the first
// positive root of f + f′s − M s²/2 (nor than f / L, L the Lipschitz bound),
// and while f′ < 0 Newton's step is safe if it stays within |f′| / M (f is
// decreasing there), a sign change then bracketing the unique root for a
// safeguarded Newton–bisection. Cf. Hart, "Sphere tracing", The Visual
// Computer 1996 (Lipschitz stepping), and Kalra & Barr, SIGGRAPH 1989
// (guaranteed ray intersection with implicit surfaces). Occluded only needs
// a yes/no: it stops at the first sign change (which proves a root) without
// refining it, and at the first tile with any root.
//
// The tile cache grows with the area seen (about 15 kB per 4 m² tile; a
// 640×480 view to a 400 m horizon builds ~20 000 tiles, ~350 MB, mostly for
// the far field); ClearCache() frees it between uses.
#pragma once

#include <atomic>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "traverse/sim/noise.h"
#include "traverse/sim/surface.h"

namespace traverse::sim {

enum class TerrainKind {
  kPolygons,  // Mars-analogue polygonal patterned ground with rocks
  kFlat,      // flat paved ground (sidewalk / asphalt)
};

struct TerrainOptions {
  TerrainKind kind = TerrainKind::kPolygons;
  uint64_t seed = 1;
  // Where the terrain is guaranteed to be defined [m, site frame]; non-empty.
  Bounds2d bounds{-20.0, 400.0, -40.0, 40.0};
  // The terrain continues this far beyond `bounds` so that views near the
  // edges have a horizon; rays leaving bounds + margin miss [m], in [0, 2000].
  double margin_m = 150.0;

  // Large-scale relief (both kinds except where noted; kFlat ignores them).
  double undulation_amplitude_m = 0.5;    // coarsest-octave amplitude, in [0, 50]
  double undulation_wavelength_m = 60.0;  // coarsest wavelength, in [5, 1e5]
  double hummock_amplitude_m = 0.02;      // in [0, 1]
  double hummock_wavelength_m = 2.0;      // in [0.2, 100]

  // Polygons (kPolygons).
  double polygon_size_m = 16.0;  // lattice spacing of the Voronoi sites ≈ cell size, in [2, 500]
  double polygon_jitter = 0.3;   // site jitter as a fraction of the spacing, in [0, 0.45]
  // Troughs as measured in such terrain: shallow and wide (TerrainRelief::kGentle).
  double trough_depth_min_m = 0.1;  // 0 <= min <= max <= 5
  double trough_depth_max_m = 0.35;
  double trough_width_min_m = 3.0;  // full width; 0 < min <= max <= polygon_size_m / 2
  double trough_width_max_m = 6.0;
  // Steepest side slope of a trough [deg], in (0, 90]: a trough whose drawn
  // depth would make its walls steeper (the steepest slope of the profile is
  // 3.08 d_e / w_e) is made shallower to this slope; 90: no limit. Where
  // troughs meet, the smooth maximum can be up to ~20 % steeper.
  double trough_max_side_slope_deg = 20.0;

  // Rocks (kPolygons).
  double rock_cover_fraction = 0.08;   // realised fraction of ground under rocks, in [0, 0.4]
  double rock_diameter_min_m = 0.03;   // equivalent diameter 2√(ab); 0.005 <= min < max <= 4
  double rock_diameter_max_m = 0.5;
  double rock_size_exponent = 2.5;     // b of N(> D) ∝ D^−b, in (0, 6]
  double rock_height_ratio_min = 0.25;  // height / (D / 2); 0 < min <= max <= 1.5
  double rock_height_ratio_max = 0.65;
  // Fraction of the rocks of D >= 15 cm with the flat-topped profile m = 3
  // (steep flanks, sharp shoulders, a crisp shadow edge), in [0, 1]; the
  // rest are shared evenly by the rounder profiles.
  double rock_plateau_fraction = 0.25;
  double rock_albedo = 0.30;           // median rock albedo, in (0, 1)
  double rock_albedo_spread = 0.35;    // σ of log albedo between rocks, in [0, 2]

  // Fine roughness (kPolygons): fBm of roughness_octaves octaves from
  // roughness_wavelength_m down, each half the wavelength and amplitude.
  double roughness_amplitude_m = 0.002;  // coarsest-octave amplitude, in [0, 0.05]
  double roughness_wavelength_m = 0.08;  // in [0.005, 10]
  int roughness_octaves = 2;             // in [1, 8]

  // Albedo (kPolygons).
  double ground_albedo = 0.20;         // median albedo of the fines, in (0, 1)
  double albedo_variation = 0.25;      // σ-like amplitude of log albedo at metre scales, in [0, 2]
  double gravel_contrast = 0.6;        // relative contrast of the gravel layers, in [0, 0.95]
  double trough_albedo_factor = 0.75;  // albedo multiplier on trough floors, in (0, 2]

  // Flat ground (kFlat).
  double flat_height_m = 0.0;              // finite
  double flat_roughness_m = 0.00025;       // micro-relief amplitude; in [0, 0.00035] (≤ 1 mm peak to peak)
  double flat_albedo = 0.30;               // median albedo, in (0, 1)
  double paving_joint_spacing_m = 0.0;     // slab joints every this many metres; 0 = none, else [0.2, 20]

  // Throws traverse::Error("TerrainOptions", "<field>", ...) for the first
  // field out of range.
  void Check() const;
};

// Relief presets for kPolygons.
enum class TerrainRelief {
  kGentle,  // the defaults: shallow, wide troughs, side slopes <= 20°
  kRough,   // narrow deep troughs (0.2–0.6 m deep, 1–3 m wide, walls up to ~60°): a stress case
};
// Rock presets for kPolygons.
enum class RockField {
  kPebbles,   // the defaults: dense small pebbles and cobbles, up to 0.5 m
  kBoulders,  // also large, sharp-shouldered rocks up to 1.2 m across with long cast shadows
};
// Sets the fields of `options` that the preset governs (and no others).
void ApplyRelief(TerrainRelief relief, TerrainOptions* options);
void ApplyRockField(RockField rocks, TerrainOptions* options);

class Terrain : public Surface {
 public:
  explicit Terrain(const TerrainOptions& options);
  ~Terrain() override;
  Terrain(const Terrain&) = delete;
  Terrain& operator=(const Terrain&) = delete;

  const TerrainOptions& options() const { return options_; }

  // Surface.
  Bounds2d bounds() const override { return options_.bounds; }
  double Height(double x, double y) const override;
  double SmoothHeight(double x, double y) const override;
  Eigen::Vector2d SmoothGradient(double x, double y) const override;
  double Albedo(double x, double y) const override;
  double FilteredAlbedo(double x, double y, double footprint_m) const override;
  Eigen::Vector3d Normal(double x, double y) const override;  // analytic
  std::optional<double> IntersectRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                     double max_range) const override;
  bool Occluded(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range) const override;
  // bounds + margin: rays beyond it miss.
  Bounds2d Domain() const override;
  // From the 2 m tile bound planes (the 16 m block maxima for large rectangles).
  double HeightBound(double x0, double y0, double x1, double y1) const override;
  void HeightAndGradientAt(double x, double y, double* z, Eigen::Vector2d* gradient) const override;
  // Grids coarser than 1/16 m generate their rocks once for the grid instead
  // of building the ray-casting tiles under every sample (the same rocks and
  // values); grids coarser than rock_diameter_max_m sample the rock-free
  // ground (every rock is below their texel). Finer grids take each sample's
  // rocks from the ray-casting tiles and evaluate the trough field once for
  // height and albedo. Both evaluate the noise fields a row at a time
  // (Fbm's row functions, CellularRow: the same bits as point by point, at
  // about half the cost).
  void SampleGrid(double x0, double y0, double spacing, int nx, int ny, float* z, float* gx, float* gy,
                  float* albedo) const override;
  // Every trough segment meeting bounds + margin.
  std::vector<TroughSegment> Troughs() const override;
  // Every rock whose centre lies in bounds() (about 20 per m² by default;
  // generated on each call, not cached).
  std::vector<Rock> Rocks() const override;

  // Rocks whose footprint's bounding circle (radius = semi-major axis) meets
  // the disc of `radius` metres around (x, y); generated locally.
  std::vector<Rock> RocksNear(double x, double y, double radius) const;
  // Height and its gradient (the visible surface). At the point the calling
  // thread's last IntersectRay hit, the rock-free part the march evaluated
  // there is reused (same bits), so Normal at a hit costs no noise evaluation.
  NoiseSample HeightAndGradient(double x, double y) const;
  // Depression of the smooth surface due to troughs at (x, y) [m], >= 0: T above.
  double TroughDepth(double x, double y) const;

  // Polygon cells (kPolygons) whose site lies in bounds + margin: the site and
  // the cell's vertices, counter-clockwise.
  struct PolygonCell {
    Eigen::Vector2d site = Eigen::Vector2d::Zero();
    std::vector<Eigen::Vector2d> vertices;
  };
  const std::vector<PolygonCell>& Polygons() const { return polygons_; }

  // An upper bound of Height over bounds + margin [m].
  double MaxHeight() const { return global_z_max_; }
  // Tiles of the lazily built ray-casting cache (2 m × 2 m each) and their
  // approximate memory [bytes]. ClearCache() frees them; it must not run concurrently
  // with any other call on this object.
  int64_t CachedTiles() const { return num_tiles_.load(std::memory_order_relaxed); }
  int64_t CacheBytes() const { return cache_bytes_.load(std::memory_order_relaxed); }
  void ClearCache();

  // Rock-profile constants, for tests: for P_m(s) = (1 − s^m)² with
  // m = {1, 1.5, 2, 3}[shape], K1 = max 2√s |P′| and K2 = max 4s|P″| + 2|P′|
  // over s ∈ [0, 1].
  static double ProfileSlopeConstant(int shape);
  static double ProfileCurvatureConstant(int shape);

  struct Tile;  // the cache's unit (terrain.cc)
  struct RockShape;

 private:
  struct Edge;
  struct Bin;
  // The noise fields the model is made of, evaluated point by point
  // (PointNoise: the reference, and the ray caster's) or for a whole row of
  // a grid at once (RowNoise::At, for SampleGrid; the same bits). The
  // functions below taking `noise` accept either.
  class PointNoise;
  class RowNoise;

  // Smooth part U − T with gradient, and the trough field alone.
  // U − T; `trough_depth`, if given, receives T.
  template <typename Noise>
  NoiseSample Smooth(double x, double y, const Noise& noise, double* trough_depth = nullptr) const;
  template <typename Noise>
  NoiseSample Undulation(double x, double y, const Noise& noise) const;
  NoiseSample TroughField(double x, double y) const;
  // Height with gradient given the rocks that may touch (x, y);
  // `trough_depth`, if given, receives T (0 without troughs).
  template <typename Noise>
  NoiseSample Evaluate(double x, double y, bool troughs, const RockShape* rocks, const uint16_t* indices, int count,
                       const Noise& noise, double* trough_depth = nullptr) const;
  // What the albedo needs beside the height: the trough depth T and the rock
  // at the point (null on the ground) with its height above the ground.
  struct GroundDetail {
    double trough = 0.0;
    const RockShape* rock = nullptr;
    double rock_height = 0.0;
  };
  // HeightAndGradient, and with `detail` also GroundDetail (the ground then
  // evaluated afresh: the ray caster's cache does not keep T).
  template <typename Noise>
  NoiseSample Sample(double x, double y, GroundDetail* detail, const Noise& noise) const;
  const Tile* GetTile(int64_t ti, int64_t tj) const;
  const Tile* BuildTile(int64_t ti, int64_t tj) const;
  // Rocks (after thinning) whose bounding circle meets the rectangle.
  std::vector<RockShape> GenerateRocks(double x0, double y0, double x1, double y1) const;
  void AppendCandidates(int size_class, int64_t ci, int64_t cj, std::vector<RockShape>* out) const;
  // Plane bounding Height over tile (ti, tj) from the undulation and the large rocks only.
  struct TilePlane {
    double z, gx, gy;  // z + gx (x − x_c) + gy (y − y_c), c the tile centre
  };
  TilePlane GetTileBound(int64_t ti, int64_t tj) const;
  // The rock at (x, y) (nullptr if none) and the tile/bin rock list.
  const RockShape* RockAt(double x, double y, double* rock_height) const;
  template <bool kShadow>
  std::optional<double> Cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range) const;
  double PolygonAlbedo(double x, double y, double footprint_m) const;
  // With the rock at (x, y) (nullptr if none) and its height there given.
  // `trough_depth`: TroughField(x, y).value when the caller has it, else NaN.
  template <typename Noise>
  double PolygonAlbedoWithRock(double x, double y, double footprint_m, const RockShape* rock, double rock_height,
                               const Noise& noise, double trough_depth = std::numeric_limits<double>::quiet_NaN()) const;
  double FlatAlbedo(double x, double y, double footprint_m) const;
  void BuildPolygons();
  void BuildBlockBounds();
  // Candidates per m² and their size exponent, for the realised cover and exponent.
  double CandidateDensity(double* candidate_exponent) const;

  TerrainOptions options_;
  uint64_t id_ = 0;  // unique per Terrain object, keys the per-thread hit cache (terrain.cc)
  // Domain: bounds + margin, snapped outward to the 16 m block grid.
  double x0_ = 0.0, y0_ = 0.0;
  int64_t num_blocks_x_ = 0, num_blocks_y_ = 0;
  int64_t num_tiles_x_ = 0, num_tiles_y_ = 0;
  std::vector<double> block_z_max_;
  double global_z_max_ = 0.0;

  Fbm undulation_, hummocks_, roughness_;
  Fbm albedo_large_, albedo_medium_, albedo_fine_, rock_texture_;
  double undulation_curvature_ = 0.0;  // curvature bound of U (both fBms)
  double undulation_slope_ = 0.0;
  double roughness_bound_ = 0.0;       // |N| <= this
  double gravel_gap_mean_ = 1.0;       // mean of the gravel gap factor

  // Troughs: segments and a 4 m grid listing the segments that reach each cell.
  std::vector<Edge> edges_;
  std::vector<uint32_t> edge_cell_begin_;
  std::vector<uint32_t> edge_cell_items_;
  int64_t edge_cells_x_ = 0, edge_cells_y_ = 0;
  std::vector<PolygonCell> polygons_;

  // Rocks.
  double rock_density_ = 0.0;      // candidates per m²
  double rock_exponent_ = 0.0;     // candidates' size exponent (steeper than the realised one)
  double rock_reach_m_ = 0.0;      // largest bounding radius of any rock
  double rock_max_height_ = 0.0;   // tallest possible rock
  double rock_split_m_ = 0.0;      // diameter between the small and large size classes
  double rock_class_fraction_[2] = {0.0, 0.0};
  double small_rock_max_height_ = 0.0;

  struct TileBoundSlot {
    std::atomic<bool> ready{false};
    std::atomic<double> z{0.0}, gx{0.0}, gy{0.0};
  };
  std::unique_ptr<TileBoundSlot[]> tile_bounds_;

  std::unique_ptr<std::atomic<const Tile*>[]> tiles_;
  mutable std::atomic<int64_t> num_tiles_{0};
  mutable std::atomic<int64_t> cache_bytes_{0};
};

}  // namespace traverse::sim
