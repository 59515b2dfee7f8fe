// The descriptor field's per-position sums in one pass over each position's neighbours,
// and their gradient in the positions (edf_ros/model/_field_kernel.py loads this file).
//
// Position x_q reads the candidate row rows[q] of the neighbour grid's table (point
// indices, padded with N at the end) and keeps the points p_j closer than r:
//   o      = (x_q - p_j) / r,   w = (1 - |o|^2)^3 a_j
//   total  = sum_j w,   num = sum_j w f_j,   dir[c, t] = sum_j w g_jc m_t(o)
// with m_t the harmonics' monomials, built by the recursion m_t = m_parent(t) o_axis(t)
// (parent -1: a degree-1 monomial). The torch version of the same sums materialises
// every pair's gathered rows and products; here each position's pairs stay in registers.
//
// "pose_energy" goes on to the whole EDF energy of a batch of poses: for pose b and query
// point k at position q = b Q + k, the field phi = (num + vacuum + dir G) / (total + kappa)
// (G sparse), the target t = D(R_b) psi_k (block by block), and
//   E_b = sum_k w_k sum_d lambda_d (phi_d - t_d)^2,
// with the gradients of E_b in the positions, in D(R_b) and in lambda, in the same pass: a
// sampling step then holds no (positions x descriptor) tensor at all.
#include <torch/extension.h>
#include <ATen/Parallel.h>
#include <algorithm>
#include <cmath>
#include <type_traits>
#include <utility>
#include <vector>

namespace {

constexpr int kMaxTerms = 64;
constexpr int64_t kMaxDegree = 5;  // of the descriptor's irreps (by_degree)
constexpr int64_t kGrain = 64;  // positions per parallel task

// body(state, begin, end) over [0, n) in chunks of `grain`, handed out to torch's threads
// as they come free (dynamic scheduling: on a shared machine one core often runs slower,
// and an even split would wait for it); state = init() once per thread (scratch buffers).
template <typename Init, typename Body>
void parallel_chunks(int64_t n, int64_t grain, Init init, Body body) {
  const int64_t chunks = (n + grain - 1) / grain;
#pragma omp parallel num_threads(at::get_num_threads()) if (chunks > 1)
  {
    auto state = init();
#pragma omp for schedule(dynamic, 1)
    for (int64_t c = 0; c < chunks; ++c) body(state, c * grain, std::min(n, (c + 1) * grain));
  }
}

template <typename scalar_t>
inline void monomials(const scalar_t* o, int64_t T, const int64_t* parent, const int64_t* axis,
                      scalar_t* m) {
  for (int64_t t = 0; t < T; ++t) m[t] = (parent[t] < 0 ? 1 : m[parent[t]]) * o[axis[t]];
}

template <typename scalar_t>
inline void monomials(const scalar_t* o, int64_t T, const int64_t* parent, const int64_t* axis,
                      scalar_t* m, scalar_t (*dm)[3]) {
  for (int64_t t = 0; t < T; ++t) {
    const int64_t a = axis[t];
    const int64_t p = parent[t];
    if (p < 0) {
      m[t] = o[a];
      dm[t][0] = dm[t][1] = dm[t][2] = 0;
      dm[t][a] = 1;
    } else {
      m[t] = m[p] * o[a];
      for (int k = 0; k < 3; ++k) dm[t][k] = dm[p][k] * o[a];
      dm[t][a] += m[p];
    }
  }
}

// What both kernels read; pointers into the (checked, contiguous) inputs.
template <typename scalar_t>
struct Inputs {
  const scalar_t* x;
  const int64_t* rows;
  const int64_t* table;
  const scalar_t* pts;
  const scalar_t* sc;
  const scalar_t* f;
  const int64_t* par;
  const int64_t* ax;
  int64_t M, K, N, D, S, C, T;
  scalar_t r2, ir;

  Inputs(const torch::Tensor& positions, const torch::Tensor& rows_, const torch::Tensor& table_,
         const torch::Tensor& points, const torch::Tensor& scalars,
         const torch::Tensor& descriptors, const torch::Tensor& parent,
         const torch::Tensor& axis, double radius)
      : x(positions.data_ptr<scalar_t>()),
        rows(rows_.data_ptr<int64_t>()),
        table(table_.data_ptr<int64_t>()),
        pts(points.data_ptr<scalar_t>()),
        sc(scalars.data_ptr<scalar_t>()),
        f(descriptors.data_ptr<scalar_t>()),
        par(parent.data_ptr<int64_t>()),
        ax(axis.data_ptr<int64_t>()),
        M(positions.size(0)),
        K(table_.size(1)),
        N(points.size(0)),
        D(descriptors.size(1)),
        S(scalars.size(1)),
        C(scalars.size(1) - 1),
        T(parent.size(0)),
        r2(static_cast<scalar_t>(radius * radius)),
        ir(static_cast<scalar_t>(1.0 / radius)) {}

  // the offset o of neighbour j of position q, or false if j is at or beyond the radius
  inline bool offset(int64_t q, int64_t j, scalar_t* o) const {
    scalar_t d2 = 0;
    for (int k = 0; k < 3; ++k) {
      o[k] = x[q * 3 + k] - pts[j * 3 + k];
      d2 += o[k] * o[k];
    }
    if (!(d2 < r2)) return false;
    for (int k = 0; k < 3; ++k) o[k] *= ir;
    return true;
  }
};

// One position's neighbours within the radius: index j, offset o = (x - p_j) / r and
// s = 1 - |o|^2 > 0, found once and read by the sums and by their gradient.
template <typename scalar_t>
struct Neighbours {
  std::vector<int64_t> j;
  std::vector<scalar_t> o, s;
  int64_t count = 0;
  explicit Neighbours(int64_t capacity) : j(capacity), o(3 * capacity), s(capacity) {}
};

template <typename scalar_t>
inline void gather(const Inputs<scalar_t>& in, int64_t q, Neighbours<scalar_t>& nb) {
  nb.count = 0;
  const int64_t* candidates = in.table + in.rows[q] * in.K;
  for (int64_t slot = 0; slot < in.K; ++slot) {
    const int64_t j = candidates[slot];
    if (j >= in.N) break;  // padding: the row's candidates are over
    scalar_t* o = nb.o.data() + 3 * nb.count;
    if (!in.offset(q, j, o)) continue;
    const scalar_t s = 1 - (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
    if (!(s > 0)) continue;  // the envelope and its derivative vanish there
    nb.j[nb.count] = j;
    nb.s[nb.count] = s;
    ++nb.count;
  }
}

// A position's sums: returns the total weight, adds to nq (D) and dq (C * T), which the
// caller zeroes. m is scratch for the monomials.
template <typename scalar_t>
inline scalar_t position_sums(const Inputs<scalar_t>& in, const Neighbours<scalar_t>& nb,
                              scalar_t* __restrict__ nq, scalar_t* __restrict__ dq,
                              scalar_t* m) {
  const int64_t D = in.D, S = in.S, C = in.C, T = in.T;
  scalar_t acc = 0;
  for (int64_t i = 0; i < nb.count; ++i) {
    const int64_t j = nb.j[i];
    const scalar_t s = nb.s[i];
    const scalar_t w = s * s * s * in.sc[j * S];
    acc += w;
    const scalar_t* __restrict__ fj = in.f + j * D;
    for (int64_t d = 0; d < D; ++d) nq[d] += w * fj[d];
    if (C > 0) {
      monomials(nb.o.data() + 3 * i, T, in.par, in.ax, m);
      for (int64_t c = 0; c < C; ++c) {
        const scalar_t wg = w * in.sc[j * S + 1 + c];
        scalar_t* __restrict__ dc = dq + c * T;
        for (int64_t t = 0; t < T; ++t) dc[t] += wg * m[t];
      }
    }
  }
  return acc;
}

// Scratch for one position's gradient: the monomials, their derivatives, h = G^T g.
template <typename scalar_t>
struct Scratch {
  scalar_t m[kMaxTerms], dm[kMaxTerms][3], h[kMaxTerms];
};

// A position's gradient g (3) of gt * total + gnq . num + gdq . dir.
template <typename scalar_t>
inline void position_gradient(const Inputs<scalar_t>& in, const Neighbours<scalar_t>& nb,
                              scalar_t gt, const scalar_t* __restrict__ gnq, const scalar_t* gdq,
                              Scratch<scalar_t>& sc, scalar_t* g) {
  const int64_t D = in.D, S = in.S, C = in.C, T = in.T;
  g[0] = g[1] = g[2] = 0;
  for (int64_t i = 0; i < nb.count; ++i) {
    const int64_t j = nb.j[i];
    const scalar_t* o = nb.o.data() + 3 * i;
    const scalar_t s = nb.s[i];
    const scalar_t a = in.sc[j * S];
    const scalar_t w = s * s * s * a;
    const scalar_t* __restrict__ fj = in.f + j * D;
    scalar_t gw = 0;  // d(loss)/d(w)
#pragma omp simd reduction(+ : gw)
    for (int64_t d = 0; d < D; ++d) gw += gnq[d] * fj[d];
    gw += gt;
    scalar_t go[3] = {0, 0, 0};  // d(loss)/d(o) through the monomials
    if (C > 0) {
      monomials(o, T, in.par, in.ax, sc.m, sc.dm);
      for (int64_t t = 0; t < T; ++t) sc.h[t] = 0;
      for (int64_t c = 0; c < C; ++c) {
        const scalar_t gc = in.sc[j * S + 1 + c];
        const scalar_t* gdc = gdq + c * T;
        for (int64_t t = 0; t < T; ++t) sc.h[t] += gdc[t] * gc;
      }
      for (int64_t t = 0; t < T; ++t) {
        gw += sc.h[t] * sc.m[t];
        for (int k = 0; k < 3; ++k) go[k] += sc.h[t] * sc.dm[t][k];
      }
    }
    const scalar_t denv = -6 * s * s * a * gw;  // d(w)/d(o) = -6 s^2 a o
    for (int k = 0; k < 3; ++k) g[k] += (denv * o[k] + w * go[k]) * in.ir;
  }
}

template <typename scalar_t>
void forward_kernel(const Inputs<scalar_t>& in, scalar_t* tot, scalar_t* nu, scalar_t* di) {
  parallel_chunks(
      in.M, kGrain, [&] { return Neighbours<scalar_t>(in.K); },
      [&](Neighbours<scalar_t>& nb, int64_t begin, int64_t end) {
        scalar_t m[kMaxTerms];
        for (int64_t q = begin; q < end; ++q) {
          gather(in, q, nb);
          tot[q] = position_sums(in, nb, nu + q * in.D, di + q * in.C * in.T, m);
        }
      });
}

template <typename scalar_t>
void backward_kernel(const Inputs<scalar_t>& in, const scalar_t* gt, const scalar_t* gn,
                     const scalar_t* gd, scalar_t* gx) {
  parallel_chunks(
      in.M, kGrain, [&] { return Neighbours<scalar_t>(in.K); },
      [&](Neighbours<scalar_t>& nb, int64_t begin, int64_t end) {
        Scratch<scalar_t> sc;
        for (int64_t q = begin; q < end; ++q) {
          gather(in, q, nb);
          position_gradient(in, nb, gt[q], gn + q * in.D, gd + q * in.C * in.T, sc, gx + q * 3);
        }
      });
}

// offset of D^l in a pose's packed Wigner matrices D^1, D^2, ... (row-major each):
// sum_{l' < l} (2l' + 1)^2 = (4 L^3 + 12 L^2 + 11 L) / 3 with L = l - 1
inline int64_t wigner_offset(int64_t l) {
  const int64_t L = l - 1;
  return (4 * L * L * L + 12 * L * L + 11 * L) / 3;
}

// A sparse matrix compressed along one axis: entries start[o]..start[o + 1] of outer
// index o have inner indices index[] and values value[].
template <typename scalar_t>
struct Compressed {
  const int64_t* start;
  const int64_t* index;
  const scalar_t* value;

  // sum over outer index o's entries of value * v[inner]
  inline scalar_t dot(int64_t o, const scalar_t* v) const {
    scalar_t sum = 0;
    for (int64_t i = start[o]; i < start[o + 1]; ++i) sum += value[i] * v[index[i]];
    return sum;
  }
};

// Checks a compressed matrix of `outer` x `inner` and views it (indices are read unchecked).
template <typename scalar_t>
Compressed<scalar_t> compressed(const torch::Tensor& start, const torch::Tensor& index,
                                const torch::Tensor& value, int64_t outer, int64_t inner) {
  for (const auto* t : {&start, &index})
    TORCH_CHECK(t->device().is_cpu() && t->is_contiguous() && t->scalar_type() == torch::kInt64,
                "indices must be int64 on the CPU");
  TORCH_CHECK(value.device().is_cpu() && value.is_contiguous() &&
                  value.scalar_type() == c10::CppTypeToScalarType<scalar_t>::value,
              "float tensors must be on the CPU, contiguous and of one dtype");
  TORCH_CHECK(start.numel() == outer + 1 && value.numel() == index.numel(),
              "G must be (C * T, D), compressed");
  const int64_t* s = start.data_ptr<int64_t>();
  const int64_t* x = index.data_ptr<int64_t>();
  TORCH_CHECK(s[0] == 0 && s[outer] == index.numel(), "bad pointers of G");
  for (int64_t o = 0; o < outer; ++o) TORCH_CHECK(s[o] <= s[o + 1], "bad pointers of G");
  for (int64_t k = 0; k < index.numel(); ++k)
    TORCH_CHECK(x[k] >= 0 && x[k] < inner, "index of G out of range");
  return {s, x, value.data_ptr<scalar_t>()};
}

// out = D v for mul consecutive (2l+1)-vectors v; Size = 2l+1 fixed at compile time so
// the small products unroll.
template <typename scalar_t, int Size>
inline void rotate(const scalar_t* __restrict__ Dl, const scalar_t* __restrict__ v, int64_t mul,
                   scalar_t* __restrict__ out) {
  for (int64_t c = 0; c < mul; ++c, v += Size, out += Size)
    for (int m = 0; m < Size; ++m) {
      scalar_t value = 0;
      for (int n = 0; n < Size; ++n) value += Dl[m * Size + n] * v[n];
      out[m] = value;
    }
}

// gD += sum_c (scale lambda diff)_c v_c^T over mul consecutive (2l+1)-blocks.
template <typename scalar_t, int Size>
inline void rotation_gradient(scalar_t scale, const scalar_t* __restrict__ lambda,
                              const scalar_t* __restrict__ diff, const scalar_t* __restrict__ v,
                              int64_t mul, scalar_t* __restrict__ gD) {
  for (int64_t c = 0; c < mul; ++c, lambda += Size, diff += Size, v += Size)
    for (int m = 0; m < Size; ++m) {
      const scalar_t g = scale * lambda[m] * diff[m];
      for (int n = 0; n < Size; ++n) gD[m * Size + n] += g * v[n];
    }
}

// Calls f with std::integral_constant<int, 2l+1> for l = 1..kMaxDegree.
template <typename F>
inline void by_degree(int64_t l, F&& f) {
  switch (l) {
    case 1: f(std::integral_constant<int, 3>{}); break;
    case 2: f(std::integral_constant<int, 5>{}); break;
    case 3: f(std::integral_constant<int, 7>{}); break;
    case 4: f(std::integral_constant<int, 9>{}); break;
    case 5: f(std::integral_constant<int, 11>{}); break;
    default: TORCH_CHECK(false, "descriptor degree above the kernel's maximum");
  }
}

// What the pose energy reads besides the field's inputs.
template <typename scalar_t>
struct PoseInputs {
  Compressed<scalar_t> g_by_row;     // G (C * T, D): row ct's nonzero columns
  Compressed<scalar_t> g_by_column;  // and column d's nonzero rows (each sum gathers)
  const scalar_t* vacuum;
  scalar_t kappa;
  const scalar_t* wigner;  // (B, W) packed D^l(R_b), l = 1..lmax
  int64_t W;
  const int64_t* blocks;  // (n, 3): start column, multiplicity, degree of each irrep block
  int64_t num_blocks;
  const scalar_t* psi;  // (Q, D) query descriptors
  const scalar_t* weights;  // (Q,) query weights (over the temperature)
  const scalar_t* lambda;   // (D,) channel weights
  int64_t Q;
};

template <typename scalar_t>
void pose_kernel(const Inputs<scalar_t>& in, const PoseInputs<scalar_t>& pose, scalar_t* E,
                 scalar_t* per_query, scalar_t* gx, scalar_t* gw, scalar_t* glam) {
  const int64_t D = in.D, CT = in.C * in.T, Q = pose.Q, W = pose.W;
  const int64_t B = in.M / Q;
  struct State {
    Neighbours<scalar_t> nb;
    std::vector<scalar_t> buffer;
  };
  auto init = [&] {
    return State{Neighbours<scalar_t>(in.K), std::vector<scalar_t>(3 * D + 2 * CT)};
  };
  const int64_t grain = std::max<int64_t>(1, kGrain / Q);  // poses per chunk
  parallel_chunks(B, grain, init, [&](State& state, int64_t begin, int64_t end) {
    Neighbours<scalar_t>& nb = state.nb;
    scalar_t* __restrict__ phi = state.buffer.data();
    scalar_t* __restrict__ gphi = phi + D;
    scalar_t* __restrict__ diff = gphi + D;  // first the target t, then phi - t
    scalar_t* __restrict__ dq = diff + D;
    scalar_t* __restrict__ gdq = dq + CT;
    Scratch<scalar_t> sc;
    for (int64_t b = begin; b < end; ++b) {
      const scalar_t* Wb = pose.wigner + b * W;
      scalar_t* gWb = gw ? gw + b * W : nullptr;
      scalar_t* glb = glam ? glam + b * D : nullptr;
      if (gWb) std::fill(gWb, gWb + W, scalar_t(0));
      if (glb) std::fill(glb, glb + D, scalar_t(0));
      scalar_t Eb = 0;
      for (int64_t k = 0; k < Q; ++k) {
        const int64_t q = b * Q + k;
        const scalar_t* __restrict__ pk = pose.psi + k * D;
        const scalar_t wk = pose.weights[k];
        for (int64_t i = 0; i < pose.num_blocks; ++i) {  // t = D(R_b) psi_k
          const int64_t start = pose.blocks[3 * i], mul = pose.blocks[3 * i + 1];
          const int64_t l = pose.blocks[3 * i + 2];
          if (l == 0) {
            std::copy(pk + start, pk + start + mul, diff + start);
            continue;
          }
          by_degree(l, [&](auto size) {
            rotate<scalar_t, decltype(size)::value>(Wb + wigner_offset(l), pk + start, mul,
                                                    diff + start);
          });
        }
        gather(in, q, nb);
        std::fill(phi, phi + D, scalar_t(0));
        std::fill(dq, dq + CT, scalar_t(0));
        const scalar_t inverse = 1 / (position_sums(in, nb, phi, dq, sc.m) + pose.kappa);
        for (int64_t d = 0; d < D; ++d)  // G is sparse: degree-l monomials feed type l
          phi[d] += pose.g_by_column.dot(d, dq);
        scalar_t energy = 0, gtot = 0;
#pragma omp simd reduction(+ : energy, gtot)
        for (int64_t d = 0; d < D; ++d) {
          phi[d] = (phi[d] + pose.vacuum[d]) * inverse;
          diff[d] = phi[d] - diff[d];
          const scalar_t weighted = pose.lambda[d] * diff[d];
          energy += weighted * diff[d];
          gphi[d] = 2 * wk * weighted * inverse;  // d(w_k e)/d(num_d)
          gtot -= gphi[d] * phi[d];                // d(w_k e)/d(total)
        }
        per_query[q] = energy;
        Eb += wk * energy;
        if (glb)
          for (int64_t d = 0; d < D; ++d) glb[d] += wk * diff[d] * diff[d];
        if (gx) {
          for (int64_t ct = 0; ct < CT; ++ct) gdq[ct] = pose.g_by_row.dot(ct, gphi);
          position_gradient(in, nb, gtot, gphi, gdq, sc, gx + q * 3);
        }
        if (gWb) {  // d(w_k e)/d(D^l)_mn = sum_c -2 w_k lambda (phi - t)_cm psi_cn
          for (int64_t i = 0; i < pose.num_blocks; ++i) {
            const int64_t start = pose.blocks[3 * i], mul = pose.blocks[3 * i + 1];
            const int64_t l = pose.blocks[3 * i + 2];
            if (l == 0) continue;
            by_degree(l, [&](auto size) {
              rotation_gradient<scalar_t, decltype(size)::value>(
                  -2 * wk, pose.lambda + start, diff + start, pk + start, mul,
                  gWb + wigner_offset(l));
            });
          }
        }
      }
      E[b] = Eb;
    }
  });
}

void check(const torch::Tensor& positions, const torch::Tensor& rows, const torch::Tensor& table,
           const torch::Tensor& points, const torch::Tensor& scalars,
           const torch::Tensor& descriptors, const torch::Tensor& parent,
           const torch::Tensor& axis) {
  TORCH_CHECK(positions.dim() == 2 && positions.size(1) == 3, "positions must be (M, 3)");
  TORCH_CHECK(rows.dim() == 1 && rows.size(0) == positions.size(0), "rows must be (M,)");
  TORCH_CHECK(table.dim() == 2 && table.size(0) > 0, "table must be (R, K)");
  TORCH_CHECK(points.dim() == 2 && points.size(1) == 3, "points must be (N, 3)");
  TORCH_CHECK(scalars.dim() == 2 && scalars.size(0) == points.size(0) && scalars.size(1) >= 1 &&
                  descriptors.dim() == 2 && descriptors.size(0) == points.size(0),
              "scalars and descriptors need one row per point");
  TORCH_CHECK(parent.numel() == axis.numel() && parent.numel() <= kMaxTerms, "bad monomials");
  for (const auto* t : {&positions, &points, &scalars, &descriptors})
    TORCH_CHECK(t->device().is_cpu() && t->is_contiguous() &&
                    t->scalar_type() == positions.scalar_type(),
                "float tensors must be on the CPU, contiguous and of one dtype");
  for (const auto* t : {&rows, &table, &parent, &axis})
    TORCH_CHECK(t->device().is_cpu() && t->is_contiguous() && t->scalar_type() == torch::kInt64,
                "indices must be int64 on the CPU");
  // indices are read unchecked in the kernels: a bad one must fail here, not read memory
  // (the table's entries are checked once per grid, in _field_kernel.py)
  const int64_t R = table.size(0);
  const int64_t* r = rows.data_ptr<int64_t>();
  for (int64_t q = 0; q < rows.numel(); ++q) TORCH_CHECK(r[q] >= 0 && r[q] < R, "row out of range");
  const int64_t* par = parent.data_ptr<int64_t>();
  const int64_t* ax = axis.data_ptr<int64_t>();
  for (int64_t t = 0; t < parent.numel(); ++t)
    TORCH_CHECK(par[t] >= -1 && par[t] < t && ax[t] >= 0 && ax[t] < 3, "bad monomial recursion");
}

}  // namespace

std::vector<torch::Tensor> field_sums_forward(torch::Tensor positions, torch::Tensor rows,
                                              torch::Tensor table, torch::Tensor points,
                                              torch::Tensor scalars, torch::Tensor descriptors,
                                              torch::Tensor parent, torch::Tensor axis,
                                              double radius) {
  check(positions, rows, table, points, scalars, descriptors, parent, axis);
  const int64_t M = positions.size(0), C = scalars.size(1) - 1, T = parent.size(0);
  auto total = torch::zeros({M}, positions.options());
  auto num = torch::zeros({M, descriptors.size(1)}, positions.options());
  auto dir = torch::zeros({M, C * T}, positions.options());
  AT_DISPATCH_FLOATING_TYPES(positions.scalar_type(), "field_sums_forward", [&] {
    const Inputs<scalar_t> in(positions, rows, table, points, scalars, descriptors, parent, axis,
                              radius);
    forward_kernel<scalar_t>(in, total.data_ptr<scalar_t>(), num.data_ptr<scalar_t>(),
                             dir.data_ptr<scalar_t>());
  });
  return {total, num, dir};
}

torch::Tensor field_sums_backward(torch::Tensor grad_total, torch::Tensor grad_num,
                                  torch::Tensor grad_dir, torch::Tensor positions,
                                  torch::Tensor rows, torch::Tensor table, torch::Tensor points,
                                  torch::Tensor scalars, torch::Tensor descriptors,
                                  torch::Tensor parent, torch::Tensor axis, double radius) {
  check(positions, rows, table, points, scalars, descriptors, parent, axis);
  const int64_t M = positions.size(0), C = scalars.size(1) - 1, T = parent.size(0);
  grad_total = grad_total.contiguous();
  grad_num = grad_num.contiguous();
  grad_dir = grad_dir.contiguous();
  TORCH_CHECK(grad_total.numel() == M && grad_num.numel() == M * descriptors.size(1) &&
                  grad_dir.numel() == M * C * T,
              "gradients must match the outputs");
  auto grad_x = torch::zeros_like(positions);
  AT_DISPATCH_FLOATING_TYPES(positions.scalar_type(), "field_sums_backward", [&] {
    const Inputs<scalar_t> in(positions, rows, table, points, scalars, descriptors, parent, axis,
                              radius);
    backward_kernel<scalar_t>(in, grad_total.data_ptr<scalar_t>(), grad_num.data_ptr<scalar_t>(),
                              grad_dir.data_ptr<scalar_t>(), grad_x.data_ptr<scalar_t>());
  });
  return grad_x;
}

// The neighbour grid's table row of each position (CellGrid.cell_rows: the cell's key
// found among the occupied cells' sorted keys; row 0, the empty row, outside them all).
template <typename scalar_t>
void cell_rows_kernel(const scalar_t* x, int64_t M, const int64_t* keys, int64_t num_keys,
                      const scalar_t* origin, const int64_t* dims, scalar_t cell, int64_t* rows) {
  parallel_chunks(
      M, 4 * kGrain, [] { return 0; },
      [&](int, int64_t begin, int64_t end) {
        for (int64_t q = begin; q < end; ++q) {
          int64_t key = 0, row = 0;
          bool inside = true;
          for (int k = 0; k < 3; ++k) {
            const scalar_t c = std::floor((x[q * 3 + k] - origin[k]) / cell);
            inside = inside && c >= 0 && c < static_cast<scalar_t>(dims[k]);
            key = key * dims[k] + (inside ? static_cast<int64_t>(c) : 0);
          }
          if (inside) {
            const int64_t* found = std::lower_bound(keys, keys + num_keys, key);
            if (found != keys + num_keys && *found == key) row = found - keys + 1;
          }
          rows[q] = row;
        }
      });
}

torch::Tensor cell_rows(const torch::Tensor& positions, const torch::Tensor& keys,
                        const torch::Tensor& origin, const torch::Tensor& dims, double cell) {
  TORCH_CHECK(positions.dim() == 2 && positions.size(1) == 3 && positions.is_contiguous() &&
                  positions.device().is_cpu(),
              "positions must be (M, 3), contiguous, on the CPU");
  TORCH_CHECK(origin.numel() == 3 && origin.is_contiguous() &&
                  origin.scalar_type() == positions.scalar_type(),
              "origin must be (3,) of the positions' dtype");
  for (const auto* t : {&keys, &dims})
    TORCH_CHECK(t->device().is_cpu() && t->is_contiguous() && t->scalar_type() == torch::kInt64,
                "indices must be int64 on the CPU");
  TORCH_CHECK(dims.numel() == 3, "dims must be (3,)");
  auto rows = torch::empty({positions.size(0)}, keys.options());
  AT_DISPATCH_FLOATING_TYPES(positions.scalar_type(), "cell_rows", [&] {
    cell_rows_kernel<scalar_t>(positions.data_ptr<scalar_t>(), positions.size(0),
                               keys.data_ptr<int64_t>(), keys.numel(),
                               origin.data_ptr<scalar_t>(), dims.data_ptr<int64_t>(),
                               static_cast<scalar_t>(cell), rows.data_ptr<int64_t>());
  });
  return rows;
}

torch::Tensor to_tensor(const std::vector<int64_t>& values, const torch::TensorOptions& index) {
  auto tensor = torch::empty({static_cast<int64_t>(values.size())}, index);
  std::copy(values.begin(), values.end(), tensor.data_ptr<int64_t>());
  return tensor;
}

// The neighbour grid's candidate table (CellGrid.__init__): cell c lists, in ascending
// order, every point p whose distance to c's box is below the radius, for the cells within
// `reach` of p's own; the same keys and rows as the torch build, which sorts (point,
// cell) pairs by key (tens of milliseconds on a three-grid scene). Counted twice over a
// dense per-cell array (a counting sort), or sorted where the box has too many cells.
template <typename scalar_t>
std::vector<torch::Tensor> cell_table_kernel(const scalar_t* p, int64_t N, const scalar_t* origin,
                                             const int64_t* dims, scalar_t cell, int64_t reach,
                                             scalar_t limit, const torch::TensorOptions& index) {
  const int64_t span = 2 * reach + 1;
  std::vector<int64_t> home(3 * N);
  for (int64_t i = 0; i < N; ++i)
    for (int k = 0; k < 3; ++k)
      home[3 * i + k] = static_cast<int64_t>(std::floor((p[3 * i + k] - origin[k]) / cell));
  // visit(i, key) for every cell within reach of point i whose box comes closer than r
  auto for_each_cell = [&](auto visit) {
    for (int64_t i = 0; i < N; ++i) {
      const scalar_t* x = p + 3 * i;
      for (int64_t a = 0; a < span; ++a)
        for (int64_t b = 0; b < span; ++b)
          for (int64_t c = 0; c < span; ++c) {
            const int64_t cells[3] = {home[3 * i] + a - reach, home[3 * i + 1] + b - reach,
                                      home[3 * i + 2] + c - reach};
            scalar_t d2 = 0;
            for (int k = 0; k < 3; ++k) {
              const scalar_t low = origin[k] + static_cast<scalar_t>(cells[k]) * cell;
              const scalar_t gap = std::max(std::max(low - x[k], x[k] - low - cell), scalar_t(0));
              d2 += gap * gap;
            }
            if (d2 < limit) {
              // inside the box by construction (CellGrid pads it by reach + 1 cells)
              for (int k = 0; k < 3; ++k)
                TORCH_CHECK(cells[k] >= 0 && cells[k] < dims[k], "cell outside the grid");
              visit(i, (cells[0] * dims[1] + cells[1]) * dims[2] + cells[2]);
            }
          }
    }
  };
  const int64_t num_cells = dims[0] * dims[1] * dims[2];
  std::vector<int64_t> keys;
  int64_t width = 0;
  if (num_cells <= (int64_t(1) << 23)) {  // 32 MB of counts at most
    std::vector<int32_t> row_of(num_cells, 0);  // first the count per cell, then its row
    for_each_cell([&](int64_t, int64_t key) { ++row_of[key]; });
    for (int64_t key = 0; key < num_cells; ++key)
      if (row_of[key]) {
        width = std::max<int64_t>(width, row_of[key]);
        keys.push_back(key);
        row_of[key] = static_cast<int32_t>(keys.size());  // row 0 is the empty row
      }
    auto table = torch::full({static_cast<int64_t>(keys.size()) + 1, width}, N, index);
    int64_t* t = table.data_ptr<int64_t>();
    std::vector<int64_t> filled(keys.size() + 1, 0);
    for_each_cell([&](int64_t i, int64_t key) {  // points in order: each row ascends
      const int64_t row = row_of[key];
      t[row * width + filled[row]++] = i;
    });
    return {to_tensor(keys, index), table};
  }
  std::vector<std::pair<int64_t, int64_t>> pairs;  // (key, point), found in point order
  for_each_cell([&](int64_t i, int64_t key) { pairs.emplace_back(key, i); });
  std::stable_sort(pairs.begin(), pairs.end(),
                   [](const auto& u, const auto& v) { return u.first < v.first; });
  std::vector<int64_t> starts;
  for (size_t j = 0; j < pairs.size(); ++j)
    if (j == 0 || pairs[j].first != pairs[j - 1].first) {
      keys.push_back(pairs[j].first);
      starts.push_back(j);
    }
  starts.push_back(pairs.size());
  for (size_t r = 0; r < keys.size(); ++r) width = std::max(width, starts[r + 1] - starts[r]);
  auto table = torch::full({static_cast<int64_t>(keys.size()) + 1, width}, N, index);
  int64_t* t = table.data_ptr<int64_t>();
  for (size_t r = 0; r < keys.size(); ++r)
    for (int64_t j = starts[r]; j < starts[r + 1]; ++j)
      t[(r + 1) * width + j - starts[r]] = pairs[j].second;
  return {to_tensor(keys, index), table};
}

std::vector<torch::Tensor> cell_table(const torch::Tensor& points, const torch::Tensor& origin,
                                      const torch::Tensor& dims, double cell, int64_t reach,
                                      double radius) {
  TORCH_CHECK(points.dim() == 2 && points.size(1) == 3 && points.is_contiguous() &&
                  points.device().is_cpu(),
              "points must be (N, 3), contiguous, on the CPU");
  TORCH_CHECK(origin.numel() == 3 && origin.is_contiguous() &&
                  origin.scalar_type() == points.scalar_type(),
              "origin must be (3,) of the points' dtype");
  TORCH_CHECK(dims.numel() == 3 && dims.is_contiguous() && dims.scalar_type() == torch::kInt64,
              "dims must be (3,) int64");
  TORCH_CHECK(reach >= 0 && cell > 0 && radius > 0, "reach >= 0, cell > 0 and radius > 0");
  TORCH_CHECK(torch::isfinite(points).all().item<bool>(), "points must be finite");
  std::vector<torch::Tensor> out;
  AT_DISPATCH_FLOATING_TYPES(points.scalar_type(), "cell_table", [&] {
    // the torch build's test, in the points' dtype: squared gap < (r (1 + 1e-6))^2
    const scalar_t limit = static_cast<scalar_t>(std::pow(radius * (1 + 1e-6), 2));
    out = cell_table_kernel<scalar_t>(points.data_ptr<scalar_t>(), points.size(0),
                                      origin.data_ptr<scalar_t>(), dims.data_ptr<int64_t>(),
                                      static_cast<scalar_t>(cell), reach, limit,
                                      dims.options());
  });
  return out;
}

// Every (query, point) pair closer than the radius, sorted by query and then point: the
// neighbour grid's candidate rows with the exact distance test of CellGrid.pairs, counted
// per query, then written (the encoder's radius graph; a dense cdist costs N x N).
template <typename scalar_t>
std::vector<torch::Tensor> grid_pairs_kernel(const scalar_t* x, int64_t M, const int64_t* rows,
                                             const int64_t* table, int64_t width,
                                             const scalar_t* p, int64_t N, scalar_t r2,
                                             const torch::TensorOptions& index) {
  auto close = [&](int64_t q, int64_t j) {
    scalar_t d2 = 0;
    for (int k = 0; k < 3; ++k) {
      const scalar_t d = p[3 * j + k] - x[3 * q + k];
      d2 += d * d;
    }
    return d2 < r2;
  };
  std::vector<int64_t> start(M + 1, 0);
  parallel_chunks(
      M, 4 * kGrain, [] { return 0; },
      [&](int, int64_t begin, int64_t end) {
        for (int64_t q = begin; q < end; ++q) {
          const int64_t* row = table + rows[q] * width;
          int64_t n = 0;
          for (int64_t c = 0; c < width && row[c] < N; ++c) n += close(q, row[c]);
          start[q + 1] = n;
        }
      });
  for (int64_t q = 0; q < M; ++q) start[q + 1] += start[q];
  auto query_index = torch::empty({start[M]}, index);
  auto point_index = torch::empty({start[M]}, index);
  int64_t* qi = query_index.data_ptr<int64_t>();
  int64_t* pi = point_index.data_ptr<int64_t>();
  parallel_chunks(
      M, 4 * kGrain, [] { return 0; },
      [&](int, int64_t begin, int64_t end) {
        for (int64_t q = begin; q < end; ++q) {
          const int64_t* row = table + rows[q] * width;
          int64_t e = start[q];
          for (int64_t c = 0; c < width && row[c] < N; ++c)
            if (close(q, row[c])) qi[e] = q, pi[e++] = row[c];
        }
      });
  return {query_index, point_index};
}

std::vector<torch::Tensor> grid_pairs(const torch::Tensor& queries, const torch::Tensor& rows,
                                      const torch::Tensor& table, const torch::Tensor& points,
                                      double radius) {
  for (const auto* t : {&queries, &points})
    TORCH_CHECK(t->dim() == 2 && t->size(1) == 3 && t->is_contiguous() && t->device().is_cpu(),
                "queries and points must be (M, 3) and (N, 3), contiguous, on the CPU");
  TORCH_CHECK(queries.scalar_type() == points.scalar_type(), "queries and points: one dtype");
  for (const auto* t : {&rows, &table})
    TORCH_CHECK(t->device().is_cpu() && t->is_contiguous() && t->scalar_type() == torch::kInt64,
                "indices must be int64 on the CPU");
  TORCH_CHECK(table.dim() == 2 && rows.numel() == queries.size(0), "one row per query");
  // a row's candidates: point indices, padded with N at its end (CellGrid's table)
  const int64_t N = points.size(0);
  TORCH_CHECK(table.numel() == 0 || (table.min().item<int64_t>() >= 0 &&
                                     table.max().item<int64_t>() <= N),
              "table entries must be point indices or the padding N");
  TORCH_CHECK(rows.numel() == 0 || (rows.min().item<int64_t>() >= 0 &&
                                    rows.max().item<int64_t>() < table.size(0)),
              "rows must index the table");
  std::vector<torch::Tensor> out;
  AT_DISPATCH_FLOATING_TYPES(points.scalar_type(), "grid_pairs", [&] {
    out = grid_pairs_kernel<scalar_t>(queries.data_ptr<scalar_t>(), queries.size(0),
                                      rows.data_ptr<int64_t>(), table.data_ptr<int64_t>(),
                                      table.size(1), points.data_ptr<scalar_t>(), N,
                                      static_cast<scalar_t>(radius * radius), rows.options());
  });
  return out;
}

std::vector<torch::Tensor> pose_energy(torch::Tensor positions, torch::Tensor rows,
                                       torch::Tensor table, torch::Tensor points,
                                       torch::Tensor scalars, torch::Tensor descriptors,
                                       torch::Tensor parent, torch::Tensor axis, double radius,
                                       torch::Tensor row_start, torch::Tensor row_columns,
                                       torch::Tensor row_values, torch::Tensor column_start,
                                       torch::Tensor column_rows, torch::Tensor column_values,
                                       torch::Tensor vacuum, double kappa, torch::Tensor wigner,
                                       torch::Tensor blocks,
                                       torch::Tensor psi, torch::Tensor weights,
                                       torch::Tensor lambda, bool grad_positions,
                                       bool grad_wigner, bool grad_lambda) {
  check(positions, rows, table, points, scalars, descriptors, parent, axis);
  const int64_t M = positions.size(0), D = descriptors.size(1);
  const int64_t CT = (scalars.size(1) - 1) * parent.size(0);
  TORCH_CHECK(blocks.device().is_cpu() && blocks.is_contiguous() &&
                  blocks.scalar_type() == torch::kInt64,
              "indices must be int64 on the CPU");
  for (const auto* t : {&vacuum, &wigner, &psi, &weights, &lambda})
    TORCH_CHECK(t->device().is_cpu() && t->is_contiguous() &&
                    t->scalar_type() == positions.scalar_type(),
                "float tensors must be on the CPU, contiguous and of one dtype");
  TORCH_CHECK(vacuum.numel() == D && lambda.numel() == D, "vacuum and lambda must be (D,)");
  TORCH_CHECK(psi.dim() == 2 && psi.size(1) == D && psi.size(0) > 0 &&
                  weights.numel() == psi.size(0),
              "psi must be (Q, D) and the weights (Q,)");
  const int64_t Q = psi.size(0);
  TORCH_CHECK(M % Q == 0, "positions must be Q per pose");
  const int64_t B = M / Q;
  TORCH_CHECK(wigner.dim() == 2 && wigner.size(0) == B, "wigner must be (B, W)");
  const int64_t W = wigner.size(1);
  TORCH_CHECK(blocks.dim() == 2 && blocks.size(1) == 3, "blocks must be (n, 3)");
  const int64_t* bl = blocks.data_ptr<int64_t>();
  int64_t covered = 0;  // the blocks must tile the descriptor, in order
  for (int64_t i = 0; i < blocks.size(0); ++i) {
    const int64_t start = bl[3 * i], mul = bl[3 * i + 1], l = bl[3 * i + 2];
    TORCH_CHECK(start == covered && mul >= 0 && l >= 0 && start + mul * (2 * l + 1) <= D,
                "irrep block outside the descriptor");
    covered = start + mul * (2 * l + 1);
    TORCH_CHECK(l <= kMaxDegree, "descriptor degree above the kernel's maximum");
    TORCH_CHECK(l == 0 || wigner_offset(l) + (2 * l + 1) * (2 * l + 1) <= W,
                "wigner lacks a degree of the descriptor");
  }
  TORCH_CHECK(covered == D, "the irrep blocks must cover the descriptor");
  auto options = positions.options();
  auto energy = torch::empty({B}, options);
  auto per_query = torch::empty({M}, options);
  auto gx = grad_positions ? torch::empty({M, 3}, options) : torch::Tensor();
  auto gw = grad_wigner ? torch::empty({B, W}, options) : torch::Tensor();
  auto glam = grad_lambda ? torch::empty({B, D}, options) : torch::Tensor();
  AT_DISPATCH_FLOATING_TYPES(positions.scalar_type(), "pose_energy", [&] {
    const Inputs<scalar_t> in(positions, rows, table, points, scalars, descriptors, parent, axis,
                              radius);
    const PoseInputs<scalar_t> pose{
        compressed<scalar_t>(row_start, row_columns, row_values, CT, D),
        compressed<scalar_t>(column_start, column_rows, column_values, D, CT),
        vacuum.data_ptr<scalar_t>(),
        static_cast<scalar_t>(kappa),
        wigner.data_ptr<scalar_t>(),
        W,
        bl,
        blocks.size(0),
        psi.data_ptr<scalar_t>(),
        weights.data_ptr<scalar_t>(),
        lambda.data_ptr<scalar_t>(),
        Q};
    pose_kernel<scalar_t>(in, pose, energy.data_ptr<scalar_t>(), per_query.data_ptr<scalar_t>(),
                          grad_positions ? gx.data_ptr<scalar_t>() : nullptr,
                          grad_wigner ? gw.data_ptr<scalar_t>() : nullptr,
                          grad_lambda ? glam.data_ptr<scalar_t>() : nullptr);
  });
  return {energy, per_query, gx, gw, glam};
}

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("forward", &field_sums_forward, "per-position weighted sums of the field");
  m.def("backward", &field_sums_backward, "gradient of those sums in the positions");
  m.def("pose_energy", &pose_energy, "EDF energy of a batch of poses, with its gradients");
  m.def("cell_rows", &cell_rows, "the neighbour grid's table row of each position");
  m.def("cell_table", &cell_table, "the neighbour grid's occupied keys and candidate table");
  m.def("grid_pairs", &grid_pairs, "every (query, point) pair closer than the radius");
}
