#include "traverse/sim/baked_surface.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <condition_variable>
#include <limits>
#include <mutex>
#include <unordered_map>
#include <vector>

#include <fmt/format.h>

#include "traverse/util/error.h"
#include "traverse/util/random.h"

namespace traverse::sim {
namespace {

constexpr int kCells = BakedSurface::kTileCells;
constexpr int kSamples = kCells + 1;            // per side of a tile
constexpr int kBlockCells = 4;                  // cells per side of a block
constexpr int kBlocks = kCells / kBlockCells;   // blocks per side of a tile
constexpr int kShards = 64;
// A tile is baked in bands of sample rows, so that threads that need a tile
// another thread is baking bake its remaining bands instead of waiting.
constexpr int kBands = 4;
constexpr int kBandRows[kBands + 1] = {0, 8, 16, 24, kSamples};
constexpr double kBoundCell[2] = {2.0, 16.0};  // [m]
// Angular diameter of the sun [rad]: the width of the penumbra per metre
// between occluder and receiver.
constexpr double kPenumbraPerMetre = 0.0093;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr float kUnset = std::numeric_limits<float>::quiet_NaN();

void Require(bool ok, const char* field, const std::string& expectation) {
  if (!ok) throw Error("BakeOptions", field, expectation);
}

// Rounds up to the next float.
float FloatUp(double v) {
  float f = static_cast<float>(v);
  if (static_cast<double>(f) < v) f = std::nextafter(f, std::numeric_limits<float>::infinity());
  return f;
}

uint64_t TileKey(int level, int64_t ti, int64_t tj) {
  return (static_cast<uint64_t>(level) << 58) | ((static_cast<uint64_t>(ti) & 0x1FFFFFFFULL) << 29) |
         (static_cast<uint64_t>(tj) & 0x1FFFFFFFULL);
}

std::atomic<uint64_t> g_next_instance{1};

}  // namespace

struct BakedSurface::Tile {
  // Samples (i, j) at (x0 + i h, y0 + j h), row-major j * kSamples + i.
  std::array<float, kSamples * kSamples> z, gx, gy, albedo;
  std::array<float, kBlocks * kBlocks> block_max;
  float max = 0.0f;
  mutable std::atomic<int64_t> last_used{0};
  // Baking: the next band to claim, bands finished, and whether the maxima
  // are in (set under the shard's mutex).
  int level = 0;
  int64_t ti = 0, tj = 0;
  std::atomic<int> next_band{0}, bands_done{0};
  bool ready = false;
};

// A tile enters the map unbaked; every thread that needs it before it is
// ready claims and bakes its remaining bands, then waits on `baked` for the
// last band's baker to finish it.
struct BakedSurface::Shard {
  std::mutex mutex;
  std::condition_variable baked;
  std::unordered_map<uint64_t, std::unique_ptr<Tile>> tiles;
};

// A ray in domain coordinates (origin relative to the domain's corner), with
// its level schedule: level(t) = max(min_level, LevelFor(t · scale)).
struct BakedSurface::Ray {
  double ox, oy, oz, dx, dy, dz;
  double scale;
  int min_level;
  double inv_dx = 0.0, inv_dy = 0.0;
  Ray(double ox_, double oy_, double oz_, double dx_, double dy_, double dz_, double scale_, int min_level_)
      : ox(ox_), oy(oy_), oz(oz_), dx(dx_), dy(dy_), dz(dz_), scale(scale_), min_level(min_level_),
        inv_dx(dx_ != 0.0 ? 1.0 / dx_ : 0.0), inv_dy(dy_ != 0.0 ? 1.0 / dy_ : 0.0) {}
  double ZAt(double t) const { return oz + dz * t; }
};

namespace {

// Per-thread direct-mapped cache of tile pointers, valid for one
// (instance, generation) of a BakedSurface.
struct TileLookup {
  static constexpr int kEntries = 1024;
  uint64_t owner = 0;
  std::array<uint64_t, kEntries> keys{};
  std::array<const BakedSurface::Tile*, kEntries> tiles{};
};
thread_local TileLookup t_lookup;

// Calls f(i, j, ta, tb) for the cells of a grid (origin 0, cell size `cell`,
// i in [0, nx), j in [0, ny)) that the ray's xy path crosses between t0 and
// t1, in order; stops and returns true when f does.
template <class R, class F>
inline bool Walk(const R& r, double t0, double t1, double x0, double y0, double cell, int64_t nx, int64_t ny, F&& f) {
  if (!(t1 > t0)) return false;
  const double px = r.ox + r.dx * t0 - x0, py = r.oy + r.dy * t0 - y0;
  int64_t i = std::clamp<int64_t>(static_cast<int64_t>(std::floor(px / cell)), 0, nx - 1);
  int64_t j = std::clamp<int64_t>(static_cast<int64_t>(std::floor(py / cell)), 0, ny - 1);
  const int64_t si = r.dx > 0 ? 1 : -1, sj = r.dy > 0 ? 1 : -1;
  double tx = r.dx == 0.0 ? kInf : (x0 + static_cast<double>(i + (r.dx > 0 ? 1 : 0)) * cell - r.ox) * r.inv_dx;
  double ty = r.dy == 0.0 ? kInf : (y0 + static_cast<double>(j + (r.dy > 0 ? 1 : 0)) * cell - r.oy) * r.inv_dy;
  const double step_x = r.dx == 0.0 ? kInf : cell * std::abs(r.inv_dx);
  const double step_y = r.dy == 0.0 ? kInf : cell * std::abs(r.inv_dy);
  double ta = t0;
  for (;;) {
    const double tb = std::max(ta, std::min({tx, ty, t1}));
    if (f(i, j, ta, tb)) return true;
    if (tb >= t1) return false;
    if (tx <= ty) {
      i += si;
      tx += step_x;
      if (i < 0 || i >= nx) return false;
    } else {
      j += sj;
      ty += step_y;
      if (j < 0 || j >= ny) return false;
    }
    ta = tb;
  }
}

// Narrows [*a, *b] to where the ray is at or below height `bound` (the
// part of a cell where it can meet a surface the bound holds); false if
// nothing remains. Exact: z(t) is linear along the ray.
template <class R>
inline bool BelowBound(const R& r, double bound, double* a, double* b) {
  if (r.dz < 0.0) {
    *a = std::max(*a, (bound - r.oz) / r.dz);
  } else if (r.dz > 0.0) {
    *b = std::min(*b, (bound - r.oz) / r.dz);
  } else if (r.oz > bound) {
    return false;
  }
  return *b >= *a;
}

// Smallest s in [0, len] with A s² + B s + C <= 0, given C > 0; or -1.
inline double FirstRoot(double a, double b, double c, double len) {
  if (c <= 0.0) return 0.0;
  if (std::abs(a) < 1e-14 * (std::abs(b) + 1e-300)) {
    if (b >= 0.0) return -1.0;
    const double s = -c / b;
    return s <= len ? s : -1.0;
  }
  const double disc = b * b - 4.0 * a * c;
  if (disc < 0.0) return -1.0;
  const double q = -0.5 * (b + std::copysign(std::sqrt(disc), b));
  double r1 = q / a, r2 = q != 0.0 ? c / q : kInf;
  if (r1 > r2) std::swap(r1, r2);
  if (r1 >= 0.0 && r1 <= len) return r1;
  if (r2 >= 0.0 && r2 <= len) return r2;
  return -1.0;
}

// Bilinear interpolation of a tile's samples over the cell whose lower-left
// sample is k, at (u, v) in [0, 1]².
inline double Bilinear(const std::array<float, kSamples * kSamples>& a, size_t k, double u, double v) {
  return (static_cast<double>(a[k]) * (1 - u) + static_cast<double>(a[k + 1]) * u) * (1 - v) +
         (static_cast<double>(a[k + kSamples]) * (1 - u) + static_cast<double>(a[k + kSamples + 1]) * u) * v;
}

}  // namespace

// A point's cell: its tile, the index of the cell's lower-left sample and
// the point's position (u, v) in the cell.
struct BakedSurface::Cell {
  const Tile* tile;
  size_t k;
  double u, v;
};

void BakeOptions::Check() const {
  Require(finest_spacing_m >= 1e-4 && finest_spacing_m <= 1.0, "finest_spacing_m",
          fmt::format("a spacing in [1e-4, 1] m, got {}", finest_spacing_m));
  Require(levels >= 1 && levels <= 20, "levels", fmt::format("a count in [1, 20], got {}", levels));
  Require(texel_per_footprint >= 0.125 && texel_per_footprint <= 8.0, "texel_per_footprint",
          fmt::format("a ratio in [0.125, 8], got {}", texel_per_footprint));
  Require(max_anisotropy >= 1.0 && max_anisotropy <= 64.0, "max_anisotropy",
          fmt::format("a ratio in [1, 64], got {}", max_anisotropy));
}

BakedSurface::BakedSurface(const Surface& surface, const BakeOptions& options)
    : surface_(surface), options_(options), shards_(std::make_unique<Shard[]>(kShards)) {
  options_.Check();
  domain_ = surface.Domain();
  if (!(domain_.x_max > domain_.x_min && domain_.y_max > domain_.y_min)) {
    throw Error("BakedSurface", "surface", "a surface with a non-empty domain");
  }
  for (int l = 0; l < options_.levels; ++l) spacing_[l] = options_.finest_spacing_m * std::ldexp(1.0, l);
  for (int g = 0; g < 2; ++g) {
    bound_nx_[g] = static_cast<int64_t>(std::ceil((domain_.x_max - domain_.x_min) / kBoundCell[g]));
    bound_ny_[g] = static_cast<int64_t>(std::ceil((domain_.y_max - domain_.y_min) / kBoundCell[g]));
    const size_t n = static_cast<size_t>(bound_nx_[g] * bound_ny_[g]);
    bounds_[g] = std::make_unique<std::atomic<float>[]>(n);
    for (size_t k = 0; k < n; ++k) bounds_[g][k].store(kUnset, std::memory_order_relaxed);
  }
  z_max_ = surface.HeightBound(domain_.x_min, domain_.y_min, domain_.x_max, domain_.y_max);
  clock_ = 1;
  instance_ = g_next_instance.fetch_add(1, std::memory_order_relaxed);
}

BakedSurface::~BakedSurface() = default;

int BakedSurface::LevelFor(double footprint_m) const {
  if (!(footprint_m > options_.finest_spacing_m)) return 0;
  const int l = static_cast<int>(std::floor(std::log2(footprint_m / options_.finest_spacing_m)));
  return std::clamp(l, 0, options_.levels - 1);
}

int64_t BakedSurface::CacheBytes() const { return CachedTiles() * static_cast<int64_t>(sizeof(Tile) + 64); }

float BakedSurface::Bound(int grid, int64_t i, int64_t j) const {
  std::atomic<float>& slot = bounds_[grid][static_cast<size_t>(j * bound_nx_[grid] + i)];
  float b = slot.load(std::memory_order_relaxed);
  if (!std::isnan(b)) return b;
  const double c = kBoundCell[grid];
  const double x0 = domain_.x_min + static_cast<double>(i) * c, y0 = domain_.y_min + static_cast<double>(j) * c;
  b = FloatUp(surface_.HeightBound(x0, y0, x0 + c, y0 + c));
  slot.store(b, std::memory_order_relaxed);  // every thread computes the same value
  return b;
}

bool BakedSurface::BakeBands(Tile* tile) const {
  const double h = spacing_[tile->level];
  const double x0 = domain_.x_min + static_cast<double>(tile->ti * kCells) * h;
  const double y0 = domain_.y_min + static_cast<double>(tile->tj * kCells) * h;
  bool finished = false;
  for (int band = tile->next_band.fetch_add(1, std::memory_order_relaxed); band < kBands;
       band = tile->next_band.fetch_add(1, std::memory_order_relaxed)) {
    const int j0 = kBandRows[band], rows = kBandRows[band + 1] - j0;
    const size_t k0 = static_cast<size_t>(j0) * kSamples;
    surface_.SampleGrid(x0, y0 + static_cast<double>(j0) * h, h, kSamples, rows, tile->z.data() + k0,
                        tile->gx.data() + k0, tile->gy.data() + k0, tile->albedo.data() + k0);
    // acq_rel: the thread finishing the last band sees every band's samples.
    if (tile->bands_done.fetch_add(1, std::memory_order_acq_rel) + 1 == kBands) {
      FinishTile(tile);
      finished = true;
    }
  }
  return finished;
}

void BakedSurface::FinishTile(Tile* tile) const {
  const float zmax = *std::max_element(tile->z.begin(), tile->z.end());
  tile->max = zmax;
  for (int bj = 0; bj < kBlocks; ++bj) {
    for (int bi = 0; bi < kBlocks; ++bi) {
      float m = -std::numeric_limits<float>::infinity();
      for (int j = bj * kBlockCells; j <= (bj + 1) * kBlockCells; ++j) {
        for (int i = bi * kBlockCells; i <= (bi + 1) * kBlockCells; ++i) {
          m = std::max(m, tile->z[static_cast<size_t>(j * kSamples + i)]);
        }
      }
      tile->block_max[static_cast<size_t>(bj * kBlocks + bi)] = m;
    }
  }
}

const BakedSurface::Tile* BakedSurface::GetTile(int level, int64_t ti, int64_t tj) const {
  const uint64_t key = TileKey(level, ti, tj);
  TileLookup& lookup = t_lookup;
  const uint64_t owner = (instance_ << 32) ^ static_cast<uint64_t>(clock_);
  if (lookup.owner != owner) {
    lookup.owner = owner;
    lookup.keys.fill(~0ULL);
  }
  const size_t slot = static_cast<size_t>(Mix64(key) & (TileLookup::kEntries - 1));
  if (lookup.keys[slot] == key) return lookup.tiles[slot];
  Shard& shard = shards_[Mix64(key ^ 0x9e3779b97f4a7c15ULL) % kShards];
  Tile* tile = nullptr;
  bool ready = false;
  {
    std::lock_guard<std::mutex> lock(shard.mutex);
    auto [it, inserted] = shard.tiles.try_emplace(key, nullptr);
    if (inserted) {
      it->second = std::make_unique<Tile>();
      it->second->level = level;
      it->second->ti = ti;
      it->second->tj = tj;
      num_tiles_.fetch_add(1, std::memory_order_relaxed);
    }
    tile = it->second.get();  // stable: the map owns tiles by pointer
    ready = tile->ready;
  }
  if (!ready) {
    if (BakeBands(tile)) {
      {
        std::lock_guard<std::mutex> lock(shard.mutex);
        tile->ready = true;
      }
      shard.baked.notify_all();
    } else {
      std::unique_lock<std::mutex> lock(shard.mutex);
      shard.baked.wait(lock, [&] { return tile->ready; });
    }
  }
  tile->last_used.store(clock_, std::memory_order_relaxed);
  lookup.keys[slot] = key;
  lookup.tiles[slot] = tile;
  return tile;
}

void BakedSurface::Trim(int64_t max_bytes) {
  if (CacheBytes() <= max_bytes) return;
  std::vector<int64_t> stamps;
  for (int s = 0; s < kShards; ++s) {
    for (const auto& [key, tile] : shards_[s].tiles) stamps.push_back(tile->last_used.load(std::memory_order_relaxed));
  }
  std::sort(stamps.begin(), stamps.end());
  const int64_t per_tile = static_cast<int64_t>(sizeof(Tile) + 64);
  const size_t keep = static_cast<size_t>(std::max<int64_t>(0, max_bytes / per_tile));
  if (stamps.size() <= keep) return;
  const int64_t cutoff = stamps[stamps.size() - keep];
  // Older than the cutoff first, then as many at the cutoff as needed
  // (which of those goes does not matter: tiles are pure functions).
  const int64_t excess_at_cutoff =
      static_cast<int64_t>(stamps.size() - keep) -
      static_cast<int64_t>(std::lower_bound(stamps.begin(), stamps.end(), cutoff) - stamps.begin());
  int64_t removed = 0, removed_at_cutoff = 0;
  for (int s = 0; s < kShards; ++s) {
    auto& tiles = shards_[s].tiles;
    for (auto it = tiles.begin(); it != tiles.end();) {
      const int64_t used = it->second->last_used.load(std::memory_order_relaxed);
      if (used < cutoff || (used == cutoff && removed_at_cutoff < excess_at_cutoff)) {
        if (used == cutoff) ++removed_at_cutoff;
        it = tiles.erase(it);
        ++removed;
      } else {
        ++it;
      }
    }
  }
  num_tiles_.fetch_sub(removed, std::memory_order_relaxed);
  ++clock_;  // invalidates every thread's lookup cache
}

BakedSurface::Cell BakedSurface::Locate(int level, double x, double y) const {
  const double h = spacing_[level];
  const double gx = (x - domain_.x_min) / h, gy = (y - domain_.y_min) / h;
  const int64_t ci = static_cast<int64_t>(std::floor(gx)), cj = static_cast<int64_t>(std::floor(gy));
  const int64_t ti = ci / kCells, tj = cj / kCells;
  const int i = std::clamp(static_cast<int>(ci - ti * kCells), 0, kCells - 1);
  const int j = std::clamp(static_cast<int>(cj - tj * kCells), 0, kCells - 1);
  return {GetTile(level, ti, tj), static_cast<size_t>(j * kSamples + i),
          std::clamp(gx - static_cast<double>(ti * kCells + i), 0.0, 1.0),
          std::clamp(gy - static_cast<double>(tj * kCells + j), 0.0, 1.0)};
}

double BakedSurface::LevelHeight(int level, double x, double y) const {
  const Cell c = Locate(level, x, y);
  return Bilinear(c.tile->z, c.k, c.u, c.v);
}

// Casts level `level` over [t0, t1]. Returns 1 with *hit (t, level, and the
// cell data for Shade) at the first crossing, 0 if none, -1 if the ray is
// below the level's surface at t0.
template <bool kShadow>
int BakedSurface::CastLevel(const Ray& r, int level, double t0, double t1, Hit* hit) const {
  const double h = spacing_[level];
  const double tile_size = h * kCells;
  const int64_t ntx = static_cast<int64_t>(std::ceil((domain_.x_max - domain_.x_min) / tile_size));
  const int64_t nty = static_cast<int64_t>(std::ceil((domain_.y_max - domain_.y_min) / tile_size));
  int result = 0;
  Walk(r, t0, t1, 0.0, 0.0, tile_size, ntx, nty, [&](int64_t ti, int64_t tj, double ta, double tb) {
    const Tile* tile = GetTile(level, ti, tj);
    const double tx0 = static_cast<double>(ti) * tile_size, ty0 = static_cast<double>(tj) * tile_size;
    if (!BelowBound(r, tile->max, &ta, &tb)) return false;
    return Walk(r, ta, tb, tx0, ty0, kBlockCells * h, kBlocks, kBlocks,
                [&](int64_t bi, int64_t bj, double ba, double bb) {
      if (!BelowBound(r, tile->block_max[static_cast<size_t>(bj * kBlocks + bi)], &ba, &bb)) return false;
      const double bx0 = tx0 + static_cast<double>(bi * kBlockCells) * h;
      const double by0 = ty0 + static_cast<double>(bj * kBlockCells) * h;
      return Walk(r, ba, bb, bx0, by0, h, kBlockCells, kBlockCells, [&](int64_t ci, int64_t cj, double ca, double cb) {
        const int i = static_cast<int>(bi * kBlockCells + ci), j = static_cast<int>(bj * kBlockCells + cj);
        const size_t k = static_cast<size_t>(j * kSamples + i);
        const double z00 = tile->z[k], z10 = tile->z[k + 1], z01 = tile->z[k + kSamples], z11 = tile->z[k + kSamples + 1];
        const double za = r.ZAt(ca), zb = r.ZAt(cb);
        if (std::min(za, zb) > std::max(std::max(z00, z10), std::max(z01, z11))) return false;
        const double cx0 = bx0 + static_cast<double>(ci) * h, cy0 = by0 + static_cast<double>(cj) * h;
        const double u0 = (r.ox + r.dx * ca - cx0) / h, v0 = (r.oy + r.dy * ca - cy0) / h;
        const double pu = r.dx / h, pv = r.dy / h;
        const double b = z10 - z00, c = z01 - z00, e = z11 - z10 - z01 + z00;
        const double qa = -e * pu * pv;
        const double qb = r.dz - (b * pu + c * pv + e * (u0 * pv + v0 * pu));
        const double qc = za - (z00 + b * u0 + c * v0 + e * u0 * v0);
        if (qc <= 0.0) {
          // Below this level's surface where the walk reached the cell: only
          // possible at the start of a level (a seam) or of the ray.
          result = kShadow ? 1 : -1;
          hit->t = ca;
          return true;
        }
        const double s = FirstRoot(qa, qb, qc, cb - ca);
        if (s < 0.0) return false;
        result = 1;
        hit->t = ca + s;
        if constexpr (!kShadow) {
          const double u = std::clamp(u0 + pu * s, 0.0, 1.0), v = std::clamp(v0 + pv * s, 0.0, 1.0);
          hit->level = level;
          hit->point = Eigen::Vector3d(domain_.x_min + cx0 + u * h, domain_.y_min + cy0 + v * h,
                                       Bilinear(tile->z, k, u, v));
          hit->normal = Eigen::Vector3d(-Bilinear(tile->gx, k, u, v), -Bilinear(tile->gy, k, u, v), 1.0).normalized();
          hit->albedo = Bilinear(tile->albedo, k, u, v);
        }
        return true;
      });
    });
  });
  return result;
}

template <bool kShadow>
bool BakedSurface::Cast(const Ray& r, double t0, double t1, int min_level, Hit* hit) const {
  // Level boundaries along the ray.
  const auto level_at = [&](double t) { return std::max(min_level, LevelFor(t * r.scale)); };
  const auto level_end = [&](int level) {
    return level + 1 >= options_.levels || r.scale <= 0.0 ? kInf : spacing_[level + 1] / r.scale;
  };
  // Casts the levels over [a, b], a stretch where the bound grids allow a hit.
  const auto cast_levels = [&](double a, double b0) {
    while (a < b0) {
      int level = level_at(a);
      while (level + 1 < options_.levels && level_end(level) <= a) ++level;  // rounding of log2
      const double b = std::min(b0, level_end(level));
      const int found = CastLevel<kShadow>(r, level, a, b, hit);
      if (found == 1) return true;
      if (found == -1) {
        if constexpr (kShadow) return true;
        // A seam: the coarser surface's crossing just before it.
        const double back = 4.0 * spacing_[level] / std::max(std::hypot(r.dx, r.dy), 1e-3);
        Hit before;
        if (CastLevel<false>(r, level, std::max(0.0, a - back), a, &before) == 1) {
          *hit = before;
        } else {
          Shade(r, level, a, hit);
        }
        return true;
      }
      if (b >= b0) break;
      a = b;
    }
    return false;
  };
  return Walk(r, t0, t1, 0.0, 0.0, kBoundCell[1], bound_nx_[1], bound_ny_[1],
              [&](int64_t i1, int64_t j1, double a1, double b1) {
    if (!BelowBound(r, Bound(1, i1, j1), &a1, &b1)) return false;
    // Where the level's blocks are as large as the fine bound cells, those
    // cells prune nothing the blocks do not (and would cost a bound each).
    if (spacing_[level_at(a1)] * kBlockCells >= kBoundCell[0]) return cast_levels(a1, b1);
    return Walk(r, a1, b1, 0.0, 0.0, kBoundCell[0], bound_nx_[0], bound_ny_[0],
                [&](int64_t i0, int64_t j0, double a0, double b0) {
      if (!BelowBound(r, Bound(0, i0, j0), &a0, &b0)) return false;
      return cast_levels(a0, b0);
    });
  });
}

void BakedSurface::Shade(const Ray& r, int level, double t, Hit* hit) const {
  const double x = domain_.x_min + r.ox + r.dx * t, y = domain_.y_min + r.oy + r.dy * t;
  const Cell c = Locate(level, x, y);
  hit->t = t;
  hit->level = level;
  hit->point = Eigen::Vector3d(x, y, r.ZAt(t));
  hit->normal =
      Eigen::Vector3d(-Bilinear(c.tile->gx, c.k, c.u, c.v), -Bilinear(c.tile->gy, c.k, c.u, c.v), 1.0).normalized();
  hit->albedo = Bilinear(c.tile->albedo, c.k, c.u, c.v);
}

namespace {

// Clips [t0, t1] of the ray to the domain box and to z <= z_max; false if empty.
bool Clip(double ox, double oy, double oz, double dx, double dy, double dz, double w, double h, double z_max,
          double* t0, double* t1) {
  const auto slab = [&](double o, double d, double lo, double hi) {
    if (d == 0.0) return o >= lo && o <= hi;
    double a = (lo - o) / d, b = (hi - o) / d;
    if (a > b) std::swap(a, b);
    *t0 = std::max(*t0, a);
    *t1 = std::min(*t1, b);
    return true;
  };
  if (!slab(ox, dx, 0.0, w) || !slab(oy, dy, 0.0, h)) return false;
  if (std::isfinite(z_max)) {
    if (dz >= 0.0) {
      if (oz > z_max) return false;
      if (dz > 0.0) *t1 = std::min(*t1, (z_max - oz) / dz);
    } else if (oz > z_max) {
      *t0 = std::max(*t0, (z_max - oz) / dz);
    }
  }
  return *t1 > *t0;
}

}  // namespace

std::optional<BakedSurface::Hit> BakedSurface::Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                                         double max_range, double pixel_angle_rad) const {
  const double min_cos = 1.0 / (options_.max_anisotropy * options_.max_anisotropy);
  const double footprint_per_m = pixel_angle_rad / std::sqrt(std::max(std::abs(dir.z()), min_cos));
  const Ray r{origin.x() - domain_.x_min, origin.y() - domain_.y_min, origin.z(), dir.x(), dir.y(), dir.z(),
              footprint_per_m * options_.texel_per_footprint, 0};
  double t0 = 0.0, t1 = max_range;
  if (!Clip(r.ox, r.oy, r.oz, r.dx, r.dy, r.dz, domain_.x_max - domain_.x_min, domain_.y_max - domain_.y_min, z_max_,
            &t0, &t1)) {
    return std::nullopt;
  }
  Hit hit;
  if (!Cast<false>(r, t0, t1, 0, &hit)) return std::nullopt;
  return hit;
}

bool BakedSurface::Occluded(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range,
                            int level) const {
  const Ray r{origin.x() - domain_.x_min, origin.y() - domain_.y_min, origin.z(), dir.x(), dir.y(), dir.z(),
              kPenumbraPerMetre, std::clamp(level, 0, options_.levels - 1)};
  double t0 = 0.0, t1 = max_range;
  if (!Clip(r.ox, r.oy, r.oz, r.dx, r.dy, r.dz, domain_.x_max - domain_.x_min, domain_.y_max - domain_.y_min, z_max_,
            &t0, &t1)) {
    return false;
  }
  Hit hit;
  return Cast<true>(r, t0, t1, r.min_level, &hit);
}

}  // namespace traverse::sim
