// A Surface baked, lazily and once per traverse, into a pyramid of height-field
// tiles, and ray casting against that pyramid: the geometry of the fast
// renderer (render.h, RenderGeometry::kBaked).
//
//   const Terrain terrain(TerrainOptions{});
//   BakedSurface baked(terrain);                 // shared by every frame of a traverse
//   std::optional<BakedSurface::Hit> hit = baked.Intersect(origin, dir, 2000.0, pixel_angle_rad);
//   // hit->t: distance to the level-hit->level surface; hit->point lies on it
//
// The pyramid. Level L samples the surface on a square grid of spacing
//   h_L = finest_spacing_m · 2^L
// aligned to the lower-left corner of surface.Domain(); level L's surface is
// the bilinear interpolation of its samples (continuous, a height field).
// Samples are taken in tiles of kTileCells × kTileCells cells: heights and
// gradients point-sampled (Surface::HeightAndGradientAt), albedo prefiltered
// to the spacing (Surface::FilteredAlbedo(x, y, h_L)). A tile is a pure
// function of (surface, level, tile index): the same bits whichever thread
// builds it and whenever, so renders are identical for every thread count and
// cache history.
//
// Level of detail. A camera ray uses, at distance t, the level whose spacing
// is the largest not above texel_per_footprint times the ray's ground
// footprint there, t · footprint_per_m (the pixel's angular size over the
// square root of the cosine between ray and ground, capped by
// max_anisotropy). The surface a ray meets is therefore the level surface of
// its distance; every hit lies exactly on the bilinear surface of the level
// reported with it (to rounding), and shading uses that level's samples, so
// back-projecting the ground-truth depth lands on the surface that was
// shaded. Where the ray passes from one level to a coarser one while below
// the coarser surface (a seam, differences of a fraction of a texel), the hit
// is the coarser surface's crossing just before the seam, found by casting
// that level back over a few cells; failing that (rare), the seam point.
//
// Acceleration. Each tile keeps the maximum of its samples and of each
// 4 × 4-cell block; a bilinear cell lies below the maximum of its corners.
// Above the tiles, a grid of 2 m cells and one of 16 m cells hold
// Surface::HeightBound, so tiles under a ray are baked only where it passes
// below a certified bound (the 2 m grid only where the level's 4 × 4-cell
// blocks are smaller than its cells: farther out it prunes nothing more). Rays walk every grid with the voxel traversal of
// Amanatides & Woo (Eurographics 1987) and intersect bilinear cells in closed
// form (the height of the patch along a ray is a quadratic in t). Cf.
// Tevs, Ihrke & Seidel, "Maximum mipmaps for fast, accurate, and scalable
// dynamic height field rendering", I3D 2008.
//
// Shadows. Occluded casts toward the sun through the pyramid, starting at
// the receiver's level and coarsening with distance s so that the spacing
// stays below the width of the sun's penumbra, s · 0.0093 (the sun's angular
// diameter): detail finer than the penumbra would be blurred by it.
//
// Memory: ~18 kB per tile. Trim() evicts the tiles least recently used
// (between frames; never concurrently with a cast).
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>

#include <Eigen/Core>

#include "traverse/sim/surface.h"

namespace traverse::sim {

struct BakeOptions {
  // Spacing of level 0 [m], in [1e-4, 1].
  double finest_spacing_m = 0.001;
  // Number of levels, in [1, 20].
  int levels = 14;
  // Texel spacing / the pixel's ground footprint, in [0.125, 8]: smaller is
  // finer geometry and texture, more tiles.
  double texel_per_footprint = 1.0;
  // Largest elongation of the footprint used for the level, in [1, 64].
  double max_anisotropy = 4.0;
  // Throws traverse::Error("BakeOptions", "<field>", ...).
  void Check() const;
};

class BakedSurface {
 public:
  static constexpr int kTileCells = 32;

  // `surface` must outlive this object. Throws traverse::Error on bad options.
  explicit BakedSurface(const Surface& surface, const BakeOptions& options = {});
  ~BakedSurface();
  BakedSurface(const BakedSurface&) = delete;
  BakedSurface& operator=(const BakedSurface&) = delete;

  const Surface& surface() const { return surface_; }
  const BakeOptions& options() const { return options_; }
  double Spacing(int level) const { return spacing_[static_cast<size_t>(level)]; }
  // The level for a ground footprint of `footprint_m`.
  int LevelFor(double footprint_m) const;

  struct Hit {
    double t = 0.0;  // distance along the unit direction
    int level = 0;
    Eigen::Vector3d point = Eigen::Vector3d::Zero();   // on the level's surface
    Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // shading normal (interpolated gradient)
    double albedo = 0.0;                                // interpolated prefiltered albedo
  };
  // First hit of the ray from `origin` along the unit `dir` within
  // `max_range`, with levels chosen for a pixel of angular size
  // `pixel_angle_rad` (see the header comment).
  std::optional<Hit> Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range,
                               double pixel_angle_rad) const;
  // True if the ray meets the pyramid within `max_range`, at levels >= `level`
  // coarsening with distance by the sun's penumbra.
  bool Occluded(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range, int level) const;
  // The level-L surface at (x, y) (bakes the tile if needed), for tests.
  double LevelHeight(int level, double x, double y) const;

  // Cache statistics and control. BeginFrame() advances the use clock that
  // Trim() evicts by; neither may run concurrently with casts.
  int64_t CachedTiles() const { return num_tiles_.load(std::memory_order_relaxed); }
  int64_t CacheBytes() const;
  void BeginFrame() { ++clock_; }
  // Evicts least recently used tiles until at most `max_bytes` remain.
  void Trim(int64_t max_bytes);

  struct Tile;

 private:
  struct Shard;
  struct Ray;
  struct Cell;
  // The cell of level `level` holding (x, y), baking its tile if needed.
  Cell Locate(int level, double x, double y) const;
  const Tile* GetTile(int level, int64_t ti, int64_t tj) const;
  // Bakes the bands of `tile` no thread has claimed yet; true if this call
  // finished the tile (its last band and its maxima).
  bool BakeBands(Tile* tile) const;
  void FinishTile(Tile* tile) const;
  float Bound(int grid, int64_t i, int64_t j) const;
  // Walks [t0, t1] of the ray over level `level` (or coarser with distance for
  // shadows); returns the hit distance, or a negative value.
  template <bool kShadow>
  bool Cast(const Ray& ray, double t0, double t1, int min_level, Hit* hit) const;
  template <bool kShadow>
  int CastLevel(const Ray& ray, int level, double t0, double t1, Hit* hit) const;
  void Shade(const Ray& ray, int level, double t, Hit* hit) const;

  const Surface& surface_;
  BakeOptions options_;
  Bounds2d domain_;
  double z_max_ = 0.0;
  double spacing_[20] = {};
  // Bound grids: [0] 2 m cells, [1] 16 m cells.
  int64_t bound_nx_[2] = {0, 0}, bound_ny_[2] = {0, 0};
  std::unique_ptr<std::atomic<float>[]> bounds_[2];
  std::unique_ptr<Shard[]> shards_;
  mutable std::atomic<int64_t> num_tiles_{0};
  int64_t clock_ = 0;
  uint64_t instance_ = 0;  // keys the per-thread tile lookup
};

}  // namespace traverse::sim
