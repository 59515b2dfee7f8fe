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
#include <torch/extension.h>
#include <ATen/Parallel.h>
#include <vector>

namespace {

constexpr int kMaxTerms = 64;
constexpr int64_t kGrain = 64;  // positions per parallel task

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

template <typename scalar_t>
void forward_kernel(const Inputs<scalar_t>& in, scalar_t* tot, scalar_t* nu, scalar_t* di) {
  const int64_t D = in.D, S = in.S, C = in.C, T = in.T;
  at::parallel_for(0, in.M, kGrain, [&](int64_t begin, int64_t end) {
    scalar_t m[kMaxTerms];
    for (int64_t q = begin; q < end; ++q) {
      scalar_t acc = 0;
      scalar_t* __restrict__ nq = nu + q * D;
      scalar_t* __restrict__ dq = di + q * C * T;
      const int64_t* candidates = in.table + in.rows[q] * in.K;
      for (int64_t slot = 0; slot < in.K; ++slot) {
        const int64_t j = candidates[slot];
        if (j >= in.N) break;  // padding: the row's candidates are over
        scalar_t o[3];
        if (!in.offset(q, j, o)) continue;
        const scalar_t s = 1 - (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
        if (!(s > 0)) continue;
        const scalar_t w = s * s * s * in.sc[j * S];
        acc += w;
        const scalar_t* __restrict__ fj = in.f + j * D;
        for (int64_t d = 0; d < D; ++d) nq[d] += w * fj[d];
        if (C > 0) {
          monomials(o, T, in.par, in.ax, m);
          for (int64_t c = 0; c < C; ++c) {
            const scalar_t wg = w * in.sc[j * S + 1 + c];
            scalar_t* __restrict__ dc = dq + c * T;
            for (int64_t t = 0; t < T; ++t) dc[t] += wg * m[t];
          }
        }
      }
      tot[q] = acc;
    }
  });
}

template <typename scalar_t>
void backward_kernel(const Inputs<scalar_t>& in, const scalar_t* gt, const scalar_t* gn,
                     const scalar_t* gd, scalar_t* gx) {
  const int64_t D = in.D, S = in.S, C = in.C, T = in.T;
  at::parallel_for(0, in.M, kGrain, [&](int64_t begin, int64_t end) {
    scalar_t m[kMaxTerms], dm[kMaxTerms][3], h[kMaxTerms];
    for (int64_t q = begin; q < end; ++q) {
      scalar_t g[3] = {0, 0, 0};
      const scalar_t* __restrict__ gnq = gn + q * D;
      const scalar_t* gdq = gd + q * C * T;
      const int64_t* candidates = in.table + in.rows[q] * in.K;
      for (int64_t slot = 0; slot < in.K; ++slot) {
        const int64_t j = candidates[slot];
        if (j >= in.N) break;
        scalar_t o[3];
        if (!in.offset(q, j, o)) continue;
        const scalar_t s = 1 - (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
        if (!(s > 0)) continue;  // the envelope and its derivative vanish there
        const scalar_t a = in.sc[j * S];
        const scalar_t w = s * s * s * a;
        const scalar_t* __restrict__ fj = in.f + j * D;
        scalar_t gw = 0;  // d(loss)/d(w)
#pragma omp simd reduction(+ : gw)
        for (int64_t d = 0; d < D; ++d) gw += gnq[d] * fj[d];
        gw += gt[q];
        scalar_t go[3] = {0, 0, 0};  // d(loss)/d(o) through the monomials
        if (C > 0) {
          monomials(o, T, in.par, in.ax, m, dm);
          for (int64_t t = 0; t < T; ++t) h[t] = 0;
          for (int64_t c = 0; c < C; ++c) {
            const scalar_t gc = in.sc[j * S + 1 + c];
            const scalar_t* gdc = gdq + c * T;
            for (int64_t t = 0; t < T; ++t) h[t] += gdc[t] * gc;
          }
          for (int64_t t = 0; t < T; ++t) {
            gw += h[t] * m[t];
            for (int k = 0; k < 3; ++k) go[k] += h[t] * dm[t][k];
          }
        }
        const scalar_t denv = -6 * s * s * a * gw;  // d(w)/d(o) = -6 s^2 a o
        for (int k = 0; k < 3; ++k) g[k] += (denv * o[k] + w * go[k]) * in.ir;
      }
      for (int k = 0; k < 3; ++k) gx[q * 3 + k] = g[k];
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

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("forward", &field_sums_forward, "per-position weighted sums of the field");
  m.def("backward", &field_sums_backward, "gradient of those sums in the positions");
}
