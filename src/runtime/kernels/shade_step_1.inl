// Step 1 of a lane block (METHOD.md §5, model.hpp), included by shade_kernels.cpp inside its
// per-ISA anonymous namespace (VF, ParamBlock, kGroup, kCrowdNQ and the ZH_* macros are its own):
// one character's passes over the block's rows, and a crowd's, whose rows are widened to float and
// whose row weights are computed once per block for all its characters.

// ---- step 1: synthesis -----------------------------------------------------------------------
// params_p = Σ_{j ∈ J_p} u_j X_p[j] (model.hpp) from the row layout (RowTables, X at the block's
// first row). Every accumulator is one chain of FMAs in row order whose terms are (u_j S_r) X[r]
// (S_r: an int8 row's scale, else 1), so one character and a crowd get the same sums bit for bit.

// One character, one pass over a block's rows: P[q + t][lane] = Σ_r u[j_r] S_r X[r][q + t][lane] for
// NQ parameters from q; X points at row 0's parameter q, rows are `stride` values apart.
template <int NQ, bool Scaled, class T>
void synthesize_pass(const T* X, std::size_t stride, const float* S, const std::uint16_t* inputs, std::size_t rows,
                     const float* u, ParamBlock& P, int q) {
  VF acc[NQ];
  for (int t = 0; t < NQ; ++t) acc[t] = vzero();
  for (std::size_t r = 0; r < rows; ++r) {
    const T* x = X + r * stride;
    const float uj = Scaled ? u[inputs[r]] * S[r] : u[inputs[r]];
    for (int t = 0; t < NQ; ++t) vfma(acc[t], uj, vload(x + t * W));
  }
  for (int t = 0; t < NQ; ++t) vstore(P.p[q + t], acc[t]);
}

// synthesize_pass<nq> for a run-time nq in 1..N.
template <int N, bool Scaled, class T>
void synthesize_pass_n(int nq, const T* X, std::size_t stride, const float* S, const std::uint16_t* inputs,
                       std::size_t rows, const float* u, ParamBlock& P, int q) {
  if constexpr (N > 1)
    if (nq < N) return synthesize_pass_n<N - 1, Scaled>(nq, X, stride, S, inputs, rows, u, P, q);
  synthesize_pass<N, Scaled>(X, stride, S, inputs, rows, u, P, q);
}

// Step 1 for one block of one character: a pass per parameter group (kGroup accumulators).
template <bool Scaled, class T>
void synthesize_block(const T* X, const float* S, const std::uint16_t* inputs, std::size_t rows, int d, const float* u,
                      ParamBlock& P) {
  for (int q0 = 0; q0 < d; q0 += kGroup) {
    const int nq = imin(kGroup, d - q0);
    synthesize_pass_n<kGroup, Scaled>(nq, X + std::size_t(q0) * rows * W, std::size_t(nq) * W, S, inputs, rows, u, P, q0);
  }
}

// A crowd, one pass: as synthesize_pass for KC characters at once (NQ·KC accumulators in registers,
// each row load serving KC characters), from float rows X (float storage, or the block's rows
// widened once by widen_rows) and the characters' row weights w[r][k] = u_k[j_r] S_r (row_weights:
// the same products), row r's at w + r·K.
template <int NQ, int KC>
void synthesize_crowd_pass(const float* X, std::size_t stride, const float* w, std::size_t K, std::size_t rows,
                           ParamBlock* P, int q) {
  VF acc[KC][NQ];
  for (int c = 0; c < KC; ++c)
    for (int t = 0; t < NQ; ++t) acc[c][t] = vzero();
#pragma GCC unroll 2
  for (std::size_t r = 0; r < rows; ++r) {
    const float* x = X + r * stride;
    VF xv[NQ];
    for (int t = 0; t < NQ; ++t) xv[t] = vload(x + t * W);
    for (int c = 0; c < KC; ++c)
      for (int t = 0; t < NQ; ++t) vfma(acc[c][t], w[r * K + c], xv[t]);
  }
  for (int c = 0; c < KC; ++c)
    for (int t = 0; t < NQ; ++t) vstore(P[c].p[q + t], acc[c][t]);
}
template <int N, int KC>
void synthesize_crowd_pass_n(int nq, const float* X, std::size_t stride, const float* w, std::size_t K,
                             std::size_t rows, ParamBlock* P, int q) {
  if constexpr (N > 1)
    if (nq < N) return synthesize_crowd_pass_n<N - 1, KC>(nq, X, stride, w, K, rows, P, q);
  synthesize_crowd_pass<N, KC>(X, stride, w, K, rows, P, q);
}
// Step 1 for one block and KC characters: passes of kCrowdNQ parameters.
template <int KC>
void synthesize_crowd_block(const float* X, const float* w, std::size_t K, std::size_t rows, int d, ParamBlock* P) {
  for (int q0 = 0; q0 < d; q0 += kGroup) {
    const int nq = imin(kGroup, d - q0);
    const float* group = X + std::size_t(q0) * rows * W;
    for (int t = 0; t < nq; t += kCrowdNQ)
      synthesize_crowd_pass_n<kCrowdNQ, KC>(imin(kCrowdNQ, nq - t), group + t * W, std::size_t(nq) * W, w, K, rows, P,
                                            q0 + t);
  }
}
// kc <= kCrowdChunk characters: w at the chunk's first character.
void synthesize_crowd_chunk(int kc, const float* X, const float* w, std::size_t K, std::size_t rows, int d,
                            ParamBlock* P) {
  static_assert(kCrowdChunk == 6, "synthesize_crowd_chunk dispatches 1..6");
  switch (kc) {
    case 1: return synthesize_crowd_block<1>(X, w, K, rows, d, P);
    case 2: return synthesize_crowd_block<2>(X, w, K, rows, d, P);
    case 3: return synthesize_crowd_block<3>(X, w, K, rows, d, P);
    case 4: return synthesize_crowd_block<4>(X, w, K, rows, d, P);
    case 5: return synthesize_crowd_block<5>(X, w, K, rows, d, P);
    default: return synthesize_crowd_block<6>(X, w, K, rows, d, P);
  }
}

// A crowd's block rows, int8 or half, as float (exact), once per block for all its characters.
template <class T>
void widen_rows(const T* X, std::size_t values, float* out) {
  for (std::size_t i = 0; i < values; i += W) vstore(out + i, vload(X + i));
}

// w[r][k] = u_k[j_r] S_r (S null: 1) for the block's rows and the crowd's K characters, from their
// inputs transposed, uT[j][k].
void row_weights(const float* uT, std::size_t K, const std::uint16_t* inputs, const float* S, std::size_t rows,
                 float* w) {
  for (std::size_t r = 0; r < rows; ++r) {
    const float* u = uT + std::size_t(inputs[r]) * K;
    float* out = w + r * K;
    if (S != nullptr) {
      const float s = S[r];
      ZH_SIMD for (std::size_t k = 0; k < K; ++k) out[k] = u[k] * s;
    } else {
      ZH_SIMD for (std::size_t k = 0; k < K; ++k) out[k] = u[k];
    }
  }
}

// Step 1 for one block of one character, from the storage the rows are in.
void synthesize_one(const RowTables& T, std::size_t r0, std::size_t rows, const float* u, ParamBlock& P) {
  const std::size_t at = r0 * std::size_t(T.d) * W;
  if (T.i8 != nullptr) synthesize_block<true>(T.i8 + at, T.scales + r0, T.inputs + r0, rows, T.d, u, P);
  else if (T.f16 != nullptr) synthesize_block<false>(T.f16 + at, nullptr, T.inputs + r0, rows, T.d, u, P);
  else synthesize_block<false>(T.f32 + at, nullptr, T.inputs + r0, rows, T.d, u, P);
}

// A crowd's block: its rows as float (X) and its row weights (w) in `work` (shade_kernels.hpp).
const float* crowd_block_rows(const BlockJob& job, std::size_t r0, std::size_t rows, float* work, const float*& w) {
  const RowTables& T = job.rows;
  const std::size_t at = r0 * std::size_t(T.d) * W, values = rows * std::size_t(T.d) * W;
  float* weights = work + values;
  row_weights(job.inputs_t, job.K, T.inputs + r0, T.i8 != nullptr ? T.scales + r0 : nullptr, rows, weights);
  w = weights;
  if (T.f32 != nullptr) return T.f32 + at;
  if (T.i8 != nullptr) widen_rows(T.i8 + at, values, work);
  else widen_rows(T.f16 + at, values, work);
  return work;
}
