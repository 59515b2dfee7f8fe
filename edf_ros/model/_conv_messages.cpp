// The encoder convolution's summed messages in one pass over each point's incoming edges
// (edf_ros/model/_conv_kernel.py loads this file; _encoder.py's _Convolution calls it).
//
// e3nn's channel-wise ("uvu") TensorProduct followed by index_add: for edge e = (s -> n)
// and path p (l1 x l2 -> l3, multiplicity U_p), in point n's row of the output
//   out[n, o_p + u d3 + k] += w[e, w_p + u] sum_i x[s, i_p + u d1 + i] M_p[i, k],
//   M_p[i, k] = sum_j c_p[i, j, k] sh[e, h_p + j],
// with c_p the path weight times the Wigner 3j symbol of the path (its nonzeros, from
// e3nn). M_p does not depend on the channel u, so it is built once per edge and path;
// torch materialises every edge's outer product x (x) sh and a tensor per path instead.
// The edges arrive sorted by destination (radius_neighbors' order), so each thread owns
// whole output rows: no atomics, and the sum over a row's edges keeps their order.
#include <torch/extension.h>
#include <ATen/Parallel.h>
#include <algorithm>

namespace {

constexpr int64_t kGrain = 16;   // destination points per parallel task
constexpr int64_t kMaxBlock = 64;  // d1 * d3 of a path (l <= 3: at most 49)

// path columns: input offset, multiplicity, d1, sh offset, output offset, d3, weight
// offset, first and end coefficient
enum Column { kIn, kMul, kD1, kSh, kOut, kD3, kWeight, kBegin, kEnd, kColumns };

// One path's messages from one edge into its destination's row: out[u, k] += w[u] (x_u M)[k].
// D1 and D3 are template constants where they are small degrees' dimensions, so that the
// compiler unrolls and vectorises the (U x D1) x (D1 x D3) product; 0 means read d1, d3.
template <typename scalar_t, int D1, int D3>
inline void apply_path(const scalar_t* M, int64_t d1, int64_t d3, int64_t mul,
                       const scalar_t* xp, const scalar_t* wp, scalar_t* op) {
  const int64_t n1 = D1 ? D1 : d1, n3 = D3 ? D3 : d3;
  for (int64_t u = 0; u < mul; ++u) {
    const scalar_t* xu = xp + u * n1;
    scalar_t* ou = op + u * n3;
    for (int64_t k = 0; k < n3; ++k) {
      scalar_t t = 0;
      for (int64_t i = 0; i < n1; ++i) t += xu[i] * M[i * n3 + k];
      ou[k] += wp[u] * t;
    }
  }
}

template <typename scalar_t, int D1>
inline void apply_path_d1(const scalar_t* M, int64_t d1, int64_t d3, int64_t mul,
                          const scalar_t* xp, const scalar_t* wp, scalar_t* op) {
  switch (d3) {
    case 1: return apply_path<scalar_t, D1, 1>(M, d1, d3, mul, xp, wp, op);
    case 3: return apply_path<scalar_t, D1, 3>(M, d1, d3, mul, xp, wp, op);
    case 5: return apply_path<scalar_t, D1, 5>(M, d1, d3, mul, xp, wp, op);
    case 7: return apply_path<scalar_t, D1, 7>(M, d1, d3, mul, xp, wp, op);
    default: return apply_path<scalar_t, D1, 0>(M, d1, d3, mul, xp, wp, op);
  }
}

template <typename scalar_t>
inline void dispatch_path(const scalar_t* M, int64_t d1, int64_t d3, int64_t mul,
                          const scalar_t* xp, const scalar_t* wp, scalar_t* op) {
  switch (d1) {
    case 1: return apply_path_d1<scalar_t, 1>(M, d1, d3, mul, xp, wp, op);
    case 3: return apply_path_d1<scalar_t, 3>(M, d1, d3, mul, xp, wp, op);
    case 5: return apply_path_d1<scalar_t, 5>(M, d1, d3, mul, xp, wp, op);
    case 7: return apply_path_d1<scalar_t, 7>(M, d1, d3, mul, xp, wp, op);
    default: return apply_path_d1<scalar_t, 0>(M, d1, d3, mul, xp, wp, op);
  }
}

template <typename scalar_t>
void messages(const scalar_t* x, int64_t Din, const int64_t* src, const int64_t* pointers,
              int64_t N, const scalar_t* sh, int64_t S, const scalar_t* w, int64_t W,
              const int64_t* paths, int64_t P, const int64_t* index, const scalar_t* value,
              scalar_t* out, int64_t Dout) {
  const int64_t chunks = (N + kGrain - 1) / kGrain;
#pragma omp parallel for num_threads(at::get_num_threads()) schedule(dynamic, 1) if (chunks > 1)
  for (int64_t c = 0; c < chunks; ++c) {
    scalar_t M[kMaxBlock];
    for (int64_t n = c * kGrain; n < std::min(N, (c + 1) * kGrain); ++n) {
      scalar_t* row = out + n * Dout;
      for (int64_t e = pointers[n]; e < pointers[n + 1]; ++e) {
        const scalar_t* xs = x + src[e] * Din;
        const scalar_t* she = sh + e * S;
        const scalar_t* we = w + e * W;
        for (int64_t p = 0; p < P; ++p) {
          const int64_t* path = paths + p * kColumns;
          const int64_t d1 = path[kD1], d3 = path[kD3];
          std::fill(M, M + d1 * d3, scalar_t(0));
          for (int64_t q = path[kBegin]; q < path[kEnd]; ++q) {
            const int64_t* ijk = index + 3 * q;
            M[ijk[0] * d3 + ijk[2]] += value[q] * she[path[kSh] + ijk[1]];
          }
          dispatch_path<scalar_t>(M, d1, d3, path[kMul], xs + path[kIn], we + path[kWeight],
                                  row + path[kOut]);
        }
      }
    }
  }
}

void check_long(const torch::Tensor& t, const char* name) {
  TORCH_CHECK(t.device().is_cpu() && t.is_contiguous() && t.scalar_type() == torch::kInt64,
              name, " must be a contiguous int64 CPU tensor");
}

}  // namespace

torch::Tensor conv_messages(torch::Tensor x, torch::Tensor src, torch::Tensor pointers,
                            torch::Tensor sh, torch::Tensor weights, torch::Tensor paths,
                            torch::Tensor index, torch::Tensor value, int64_t out_dim) {
  check_long(src, "src");
  check_long(pointers, "pointers");
  check_long(paths, "paths");
  check_long(index, "index");
  for (const auto* t : {&x, &sh, &weights, &value}) {
    TORCH_CHECK(t->device().is_cpu() && t->is_contiguous() && t->scalar_type() == x.scalar_type(),
                "x, sh, weights and value must be contiguous CPU tensors of one dtype");
  }
  TORCH_CHECK(x.dim() == 2 && sh.dim() == 2 && weights.dim() == 2, "x, sh, weights: 2-d");
  const int64_t N = x.size(0), E = src.size(0), P = paths.size(0);
  TORCH_CHECK(pointers.numel() == N + 1, "pointers must be (N + 1,)");
  TORCH_CHECK(sh.size(0) == E && weights.size(0) == E, "sh and weights need a row per edge");
  TORCH_CHECK(paths.dim() == 2 && paths.size(1) == kColumns, "paths must be (P, 9)");
  TORCH_CHECK(index.dim() == 2 && index.size(1) == 3 && value.numel() == index.size(0),
              "index must be (K, 3) and value (K,)");
  const int64_t* ptr = pointers.data_ptr<int64_t>();
  TORCH_CHECK(ptr[0] == 0 && ptr[N] == E, "pointers must span the edges");
  for (int64_t n = 0; n < N; ++n) TORCH_CHECK(ptr[n] <= ptr[n + 1], "pointers must not fall");
  const int64_t* s = src.data_ptr<int64_t>();
  for (int64_t e = 0; e < E; ++e) TORCH_CHECK(s[e] >= 0 && s[e] < N, "src out of range");
  const int64_t* pa = paths.data_ptr<int64_t>();
  const int64_t* ix = index.data_ptr<int64_t>();
  for (int64_t p = 0; p < P; ++p) {
    const int64_t* path = pa + p * kColumns;
    const int64_t d1 = path[kD1], d3 = path[kD3];
    TORCH_CHECK(d1 * d3 <= kMaxBlock, "a path's block exceeds the kernel's maximum");
    TORCH_CHECK(path[kIn] >= 0 && path[kIn] + path[kMul] * d1 <= x.size(1) &&
                    path[kOut] >= 0 && path[kOut] + path[kMul] * d3 <= out_dim &&
                    path[kWeight] >= 0 && path[kWeight] + path[kMul] <= weights.size(1) &&
                    path[kBegin] >= 0 && path[kBegin] <= path[kEnd] &&
                    path[kEnd] <= index.size(0),
                "a path reaches outside its tensors");
    for (int64_t q = path[kBegin]; q < path[kEnd]; ++q) {
      TORCH_CHECK(ix[3 * q] >= 0 && ix[3 * q] < d1 && ix[3 * q + 2] >= 0 &&
                      ix[3 * q + 2] < d3 && ix[3 * q + 1] >= 0 &&
                      path[kSh] + ix[3 * q + 1] < sh.size(1),
                  "a coefficient's index is outside its path");
    }
  }
  auto out = torch::zeros({N, out_dim}, x.options());
  AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "conv_messages", [&] {
    messages<scalar_t>(x.data_ptr<scalar_t>(), x.size(1), s, ptr, N, sh.data_ptr<scalar_t>(),
                       sh.size(1), weights.data_ptr<scalar_t>(), weights.size(1), pa, P, ix,
                       value.data_ptr<scalar_t>(), out.data_ptr<scalar_t>(), out_dim);
  });
  return out;
}

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("conv_messages", &conv_messages, "summed uvu tensor-product messages per point");
}
