// Internals of the fast CPU paths: the per-ISA kernels (shade_kernels.inl, compiled once per ISA by
// shade_kernels_<isa>.cpp) and the plain data they read. Everything here is built once (tables) or
// per frame (jobs) by shade_fast.cpp and shade_skin_tables.cpp at the build's baseline ISA; the kernels only
// compute. docs/runtime.md describes the layout and the dispatch.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <new>
#include <vector>

#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/isa.hpp"
#include "zhskin/runtime/shade_fast.hpp"

namespace zhskin::fast {

inline constexpr int W = kShadeLanes;
inline constexpr int kMaxParams = 3 * 7;  // d <= 21 (kUnitXYZ with 3 lobes: 19; SH: 16)
inline constexpr int kCrowdChunk = 6;     // characters per step-1 pass of a crowd

// 64-byte aligned storage for the lane tables (one 16-float row is one cache line).
template <class T>
struct AlignedAllocator {
  using value_type = T;
  AlignedAllocator() = default;
  template <class U>
  AlignedAllocator(const AlignedAllocator<U>&) {}
  T* allocate(std::size_t n) { return static_cast<T*>(::operator new(n * sizeof(T), std::align_val_t(64))); }
  void deallocate(T* p, std::size_t) { ::operator delete(p, std::align_val_t(64)); }
  template <class U>
  bool operator==(const AlignedAllocator<U>&) const { return true; }
};
template <class T>
using AlignedVector = std::vector<T, AlignedAllocator<T>>;

// Step 0's tables (ShadeTables: skinning fused into the block loop) in blocks of W vertices: the rest attributes, and per block the union of the bones
// its vertices use with W lane weights each (0 where a vertex does not use the bone), so that the
// blend M = Σ_j w_j S_j is one broadcast FMA per (bone, matrix entry) for all lanes. Padding lanes
// repeat the last vertex (finite, never stored).
struct SkinBlocks {
  std::size_t n = 0, blocks = 0, bones = 0;  // vertices, blocks, the character's bone count
  AlignedVector<float> rest;                 // [block][p x y z, n x y z, t x y z][lane]
  std::vector<std::uint32_t> bone_rows;      // blocks + 1: block b uses rows [bone_rows[b], bone_rows[b+1])
  std::vector<std::uint32_t> bone;           // per row: the bone
  AlignedVector<float> weight;               // per row: W lane weights
};
SkinBlocks make_skin_blocks(const Character& c);  // shade_skin_tables.cpp

// A blend that collapses the tangent plane (|n'| or |t'| ≈ 0, e.g. 50/50 across a half turn):
// n' = A n_rest (else n_rest) and t from its Frisvad basis, in double (baseline code
// called from the kernels; shade_skin_tables.cpp). a: the blended 3x3 (row-major), n0: the rest
// normal; frame out: t, b, n.
void repair_collapsed_frame(const float a[9], const float n0[3], bool n_zero, float t[3], float b[3], float n[3]);

// Bone matrices as float 3x4 row-major (12 per bone) from the skinning matrices.
void pack_bone_matrices(const std::vector<Mat4>& skinning, float* out);

// The fixed zonal axes of sh_axes.hpp in float, with the band matrices of bands 2 and 3.
struct ZonalTables {
  float u1[3][3], u2[5][3], u3[7][3];  // [axis][xyz]
  float band2[5][5], band3[7][7];      // Y_l(U)[m][k] = y_lm(u_k): zonal weights -> SH band
  float inv2[5][5], inv3[7][7];        // Y_l(U)⁻¹[k][m]: SH band -> zonal weights
};
const ZonalTables& zonal_tables();  // shade_fast_block.cpp


// Step 1's rows re-laid per block of W vertices (ShadeTables): block b's rows (the union of its
// vertices' inputs) hold d × W values each, grouped by `group` parameters: for the parameters
// [q0, q0 + nq), nq = min(group, d - q0), every row's nq × W lanes follow each other, so a pass
// over the rows for that group reads one contiguous span and keeps its accumulators in registers.
struct RowTables {
  const std::uint32_t* rows = nullptr;   // blocks + 1
  const std::uint16_t* inputs = nullptr; // per block row: the input index j
  const float* f32 = nullptr;            // one of the three
  const std::uint16_t* f16 = nullptr;    // IEEE halves
  const std::int8_t* i8 = nullptr;       // int8, times scales[block row]
  const float* scales = nullptr;
  int d = 0, group = 4;
};
inline std::size_t row_layout_index(std::size_t block_base, std::size_t rows, int d, int group, std::size_t row, int q,
                                    int lane) {
  const int q0 = q / group * group, nq = d - q0 < group ? d - q0 : group;
  return block_base + (std::size_t(q0) * rows + row * nq + std::size_t(q - q0)) * W + std::size_t(lane);
}

// The lit modes' per-frame constants (FastLitFrame, shade_fast.hpp; shade_fast_lit.cpp builds
// them): the light terms' kernel, the lights and their pieces, the prefiltered residual's levels.
struct LitLevel {
  const float* rgb = nullptr;  // PrefilteredEnvironment::map: width × height × 3
  int width = 0, height = 0;
  float weight = 0;            // its share of P (the chain's log(α+1) mix)
};
struct LitConsts {
  bool hybrid = false;       // else the lights mode
  bool translucent = false;  // §6's back terms (hybrid: τ P(-n) here; lights: the SH back in FrameConsts)
  bool hemisphere = false;   // shadows off: V_j = [ω_j·n > 0]
  float tau = 0;
  float alpha = 1, norm = 0;  // ρ(z) = norm · z^α for z > 0 (Phong; diffuse: α = 1, norm = 1/π)
  float open_t[4] = {};       // S(1)'s transfer t = √(4π) M e_0: t_{l(l+1)} = √(4π) M[l(l+1)][0]
  int lights = 0;
  float dir[kMaxFastLights][3] = {};  // ω_j, world
  int first[kMaxFastLights + 1] = {};  // light j's pieces [first[j], first[j + 1])
  float pdir[kMaxFastLightPieces][3] = {}, ppow[kMaxFastLightPieces][3] = {};  // ω_jk, E_jk
  float to_map[3][3] = {};  // rotationᵀ: world -> map direction (row-major)
  int levels = 0;
  LitLevel level[2];
  const float* vis = nullptr;  // caller's V: (character × n + vertex) × lights, or null
};
// Validates a frame's lit part and builds its constants (Error naming the problem). characters:
// how many characters the call shades (the visibility array's length is characters × n × lights).
LitConsts make_lit_consts(const FastShadeFrame& frame, std::size_t n, std::size_t characters);

// Steps 0-5 for blocks [b0, b1) of K characters (blocks outer, characters inner, kCrowdChunk
// characters per step-1 pass: a block's rows are read once per frame for all characters).
struct BlockJob {
  const FrameConsts* c = nullptr;
  const ZonalTables* z = nullptr;
  const SkinBlocks* skin = nullptr;
  RowTables rows;
  std::size_t n = 0;
  const CharacterJob* chars = nullptr;
  std::size_t K = 0;
  const LitConsts* lit = nullptr;  // the lit modes, or null
  const float* inputs_t = nullptr;  // a crowd's step-1 inputs transposed, [j][k] (K per row), or null
  const float* inputs_kj = nullptr;  // the same as [k][j] (F per character), or null
  std::size_t F = 0;                 // step-1 inputs per character
  bool tiles = false;                // a crowd's int8 step 1 on AMX tiles (Isa::amx kernels only)
};

struct Kernels {
  Isa isa;
  int group;  // RowTables::group this ISA's step 1 reads
  // work: for a crowd (K > 1 characters with inputs), 64-byte aligned floats for one block's rows
  // as float and its row weights, max_block_rows × (d × W + K), or (Isa::amx) its tile operands,
  // padded(max_block_rows) × (d × W + padded(K)) (crowd_tiles.hpp); else null.
  void (*shade_blocks)(const BlockJob& job, float* work, std::size_t b0, std::size_t b1);
  // The SH rotation of steps 3 (tests/runtime/shade_isa_test): out = D(Z(α) Y(β) Z(γ)) in for W lanes,
  // angles[6][W] = cos γ, sin γ, cos β, sin β, cos α, sin α; in, out [16][W] (bands 0-3).
  void (*rotate_sh)(const float* angles, const float* in, float* out);
};
const Kernels& kernels(Isa isa);  // Error for an ISA not compiled in
const Kernels& kernels_scalar();
const Kernels& kernels_avx2();
const Kernels& kernels_avx512();  // only with ZHSKIN_HAVE_AVX512_KERNELS
const Kernels& kernels_amx();     // the avx512 kernels with a crowd's step 1 on tiles (ZHSKIN_HAVE_AMX_KERNELS)

// Runs body(b0, b1) over [0, blocks) split into exactly T equal ranges, T the threads the caller may
// use now (the oneTBB arena's concurrency under any global_control limit; 1 for serial): a fixed
// split, one task per thread, nothing allocated (shade_fast.cpp).
// body(t, b0, b1) for range t of T (block_range_count).
std::size_t block_range_count(std::size_t blocks, Threading threading);
void for_block_ranges(std::size_t blocks, Threading threading,
                      void (*body)(const void* ctx, std::size_t t, std::size_t b0, std::size_t b1), const void* ctx);
template <class F>
void for_block_ranges(std::size_t blocks, Threading threading, const F& body) {
  for_block_ranges(
      blocks, threading,
      [](const void* ctx, std::size_t t, std::size_t b0, std::size_t b1) { (*static_cast<const F*>(ctx))(t, b0, b1); },
      &body);
}

}  // namespace zhskin::fast
