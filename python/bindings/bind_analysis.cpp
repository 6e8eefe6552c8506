// Bindings: modal analysis, batch sweeps, critical speed (hitchdyn/modal.hpp, hitchdyn/sweep.hpp).
// Every batch call checks its arguments first (ValueError naming the argument and the bound),
// then runs the batch in C++ with the GIL released, in chunks of about 0.05 s between which Ctrl-C
// is checked (KeyboardInterrupt; the partial results are dropped).
#include <algorithm>
#include <complex>
#include <string>
#include <system_error>
#include <thread>
#include <type_traits>
#include <vector>

#include <hitchdyn/modal.hpp>
#include <hitchdyn/sweep.hpp>

#include "common.hpp"
#include "interrupt.hpp"
#include "sweep_args.hpp"

namespace py = pybind11;
using namespace hitchdyn;
using namespace hitchdyn::py_bind;

namespace {

using CArray = py::array_t<std::complex<double>>;

template <int N>
py::dict modal_dict(const Modal<N>* ms, const Status* st, py::ssize_t n, bool single) {
  std::vector<py::ssize_t> s1 = single ? std::vector<py::ssize_t>{N} : std::vector<py::ssize_t>{n, N};
  std::vector<py::ssize_t> s2 = single ? std::vector<py::ssize_t>{N, N} : std::vector<py::ssize_t>{n, N, N};
  CArray ev(s1), V(s2);
  py::array_t<double> P(s2), z(s1), wn(s1), wd(s1), ts(s1);
  py::array_t<int> lab(s1), status(single ? std::vector<py::ssize_t>{} : std::vector<py::ssize_t>{n});
  auto* pev = ev.mutable_data();
  auto* pV = V.mutable_data();
  double *pP = P.mutable_data(), *pz = z.mutable_data(), *pwn = wn.mutable_data(), *pwd = wd.mutable_data(),
         *pts = ts.mutable_data();
  int* pl = lab.mutable_data();
  int* pst = status.mutable_data();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (py::ssize_t k = 0; k < n; ++k) {
    const bool ok = st[k] == Status::Ok;
    pst[k] = static_cast<int>(st[k]);
    const Modal<N>& m = ms[k];
    for (int i = 0; i < N; ++i) {
      const py::ssize_t o = k * N + i;
      pev[o] = ok ? m.eigenvalues[i] : std::complex<double>(nan, nan);
      pz[o] = ok ? m.damping[i] : nan;
      pwn[o] = ok ? m.natural_frequency[i] : nan;
      pwd[o] = ok ? m.damped_frequency[i] : nan;
      pts[o] = ok ? m.trailer_share[i] : nan;
      pl[o] = ok ? static_cast<int>(m.label[i]) : -1;
      for (int j = 0; j < N; ++j) {
        // row i = state, column j = mode, as in V[:, j]
        const py::ssize_t q = k * N * N + i * N + j;
        pV[q] = ok ? m.eigenvectors(i, j) : std::complex<double>(nan, nan);
        pP[q] = ok ? m.participation(i, j) : nan;
      }
    }
  }
  py::dict d;
  d["eigenvalues"] = ev;
  d["eigenvectors"] = V;
  d["participation"] = P;
  d["damping"] = z;
  d["natural_frequency"] = wn;
  d["damped_frequency"] = wd;
  d["trailer_share"] = ts;
  d["label"] = lab;
  if (!single) d["status"] = status;
  return d;
}

py::dict modal_py(const py::object& A_obj) {
  const Array a = real_array(A_obj, "A");
  const py::ssize_t n = a.ndim() == 2 ? a.shape(0) : -1;
  if (n != 2 && n != 4) throw py::value_error("A must be a square state matrix of shape (2, 2) or (4, 4)");
  auto run = [&](auto size) {
    constexpr int N = decltype(size)::value;
    Modal<N> m;
    Status st = modal(from_numpy<Eigen::Matrix<double, N, N>>(A_obj, "A", N, N), m);
    if (st != Status::Ok) raise_status(st, "modal");
    return modal_dict<N>(&m, &st, 1, true);
  };
  return n == 4 ? run(std::integral_constant<int, 4>{}) : run(std::integral_constant<int, 2>{});
}

// The points of a sweep are independent: the range [b0, b1) in contiguous pieces on `threads` threads
// (0: one per core). The result is the same as one thread's, bit for bit.
template <int N>
void points_in_parallel(const Params<>& p, double u, const Variable& var, const std::vector<double>& vals,
                        std::vector<Modal<N>>& out, std::vector<Status>& st, int b0, int b1, int threads) {
  const int n = b1 - b0;
  int workers = threads > 0 ? threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  workers = std::max(1, std::min(workers, n / 2048));  // small sweeps are not worth a thread
  if (workers <= 1) {
    modal_points<N>(p, u, var, vals.data(), b0, b1, out.data(), st.data());
  } else {
    std::vector<std::thread> pool;
    pool.reserve(static_cast<std::size_t>(workers));
    int done = b0;  // ranges [b0, done) handed to a thread
    for (int w = 0; w < workers; ++w) {
      const int b = b0 + static_cast<int>(static_cast<long long>(n) * w / workers);
      const int e = b0 + static_cast<int>(static_cast<long long>(n) * (w + 1) / workers);
      try {
        pool.emplace_back([&, b, e] { modal_points<N>(p, u, var, vals.data(), b, e, out.data(), st.data()); });
      } catch (const std::system_error&) {
        break;  // no thread to be had: the rest runs here
      }
      done = e;
    }
    modal_points<N>(p, u, var, vals.data(), done, b1, out.data(), st.data());
    for (auto& t : pool) t.join();
  }
}

// A whole sweep: the points in chunks of about kChunkSeconds each with the GIL released, checking for
// Ctrl-C between them (KeyboardInterrupt), then the tracking pass in order.
template <int N>
void sweep_interruptible(const Params<>& p, double u, const Variable& var, const std::vector<double>& vals,
                         std::vector<Modal<N>>& out, std::vector<Status>& st, bool tracking, int threads) {
  run_in_chunks(vals.size(), [&](std::size_t b, std::size_t e) {
    points_in_parallel<N>(p, u, var, vals, out, st, static_cast<int>(b), static_cast<int>(e), threads);
  }, 1024);
  if (tracking) {
    py::gil_scoped_release release;
    track_sweep<N>(vals.data(), static_cast<int>(vals.size()), out.data(), st.data());
  }
}

py::dict modal_sweep_py(const Params<>& p, double u, const std::string& name, const py::object& values,
                        bool scale_inertia, const std::string& model, bool tracking, int threads,
                        const std::string& values_name) {
  speed_arg(u);
  const Variable var = variable(name, scale_inertia, "name");
  const std::vector<double> vals = vector_arg(values, values_name.c_str());  // named so in the errors
  check_values(p, u, var, vals, values_name.c_str());
  const py::ssize_t n = static_cast<py::ssize_t>(vals.size());
  if (threads < 0 || threads > 64)
    throw py::value_error("threads = " + std::to_string(threads) + " is invalid: must be in [0, 64] (0: one per core)");
  std::vector<Status> st(vals.size(), Status::Ok);
  if (model == "linear") {
    std::vector<Modal<4>> out(vals.size());
    sweep_interruptible<4>(p, u, var, vals, out, st, tracking, threads);
    return modal_dict<4>(out.data(), st.data(), n, false);
  }
  if (model == "bicycle") {
    std::vector<Modal<2>> out(vals.size());
    sweep_interruptible<2>(p, u, var, vals, out, st, tracking, threads);
    return modal_dict<2>(out.data(), st.data(), n, false);
  }
  throw py::value_error("model = '" + model + "' is invalid: must be 'linear' or 'bicycle'");
}

py::dict stability_limit_py(const Params<>& p, double u_max, int grid, double rel_tol) {
  if (!std::isfinite(u_max) || u_max < kMinSpeed)
    throw py::value_error("u_max = " + num(u_max) + " m/s is invalid: must be finite and >= " + num(kMinSpeed) + " m/s");
  if (grid < 1) throw py::value_error("grid = " + std::to_string(grid) + " is invalid: must be >= 1");
  if (!(rel_tol >= kMinStabilityRelTol) || !(rel_tol < 1e-2))
    throw py::value_error("rel_tol = " + num(rel_tol) + " is invalid: must be >= " + num(kMinStabilityRelTol) +
                          " and < 0.01");
  StabilityLimit lim;
  StabilityOptions opt;
  opt.grid = grid;
  opt.rel_tol = rel_tol;
  Check c;
  Status s;
  {
    py::gil_scoped_release release;
    s = stability_limit(p, u_max, lim, opt, &c);
  }
  if (!c) raise_check(c);
  if (s != Status::Ok) raise_status(s, "stability_limit");
  return py::dict(py::arg("speed") = lim.speed, py::arg("found") = lim.found, py::arg("oscillatory") = lim.oscillatory,
                  py::arg("frequency_hz") = lim.frequency_hz, py::arg("eigenvalue") = lim.eigenvalue);
}

double trailer_damping_py(const Params<>& p, double u) {
  double z = 0.0;
  call_setup(u, [&](Check* c) { return trailer_damping(p, u, z, c); }, "trailer_damping");
  return z;
}

py::dict grid_sweep_py(const Params<>& p, double u, const std::string& name1, const py::object& values1,
                       bool scale_inertia1, const std::string& name2, const py::object& values2, bool scale_inertia2,
                       bool critical, double u_max) {
  const GridArgs g = grid_args(p, u, name1, values1, scale_inertia1, name2, values2, scale_inertia2, critical, u_max);
  const Variable &v1 = g.v1, &v2 = g.v2;
  const std::vector<double>&a = g.a, &b = g.b;
  const py::ssize_t n1 = g.n1, n2 = g.n2;
  py::array_t<double> abscissa({n1, n2}), zeta({n1, n2}), crit({n1, n2});
  std::vector<Status> st(a.size() * b.size(), Status::Ok);
  double* pa = abscissa.mutable_data();
  double* pz = zeta.mutable_data();
  double* pc = critical ? crit.mutable_data() : nullptr;
  // row by row in chunks of about kChunkSeconds, GIL released, Ctrl-C checked between chunks
  run_in_chunks(a.size(), [&](std::size_t r0, std::size_t r1) {
    const std::size_t o = r0 * b.size();
    grid_sweep(p, u, v1, a.data() + r0, static_cast<int>(r1 - r0), v2, b.data(), static_cast<int>(n2), pa + o, pz + o,
               pc != nullptr ? pc + o : nullptr, u_max, st.data() + o);
  });
  py::dict d;
  d["abscissa"] = abscissa;
  d["zeta_trailer"] = zeta;
  if (critical) d["critical_speed"] = crit;
  d["status"] = status_grid(st, n1, n2);
  return d;
}

}  // namespace

void bind_analysis(py::module_& m) {
  m.def("modal", &modal_py, py::arg("A"),
        "Modal decomposition of a (2, 2) or (4, 4) state matrix: eigenvalues, unit eigenvectors, "
        "participation factors, damping, natural and damped frequency, trailer share, label.");
  m.def("modal_sweep", &modal_sweep_py, py::arg("p"), py::arg("u"), py::arg("name"), py::arg("values"),
        py::arg("scale_inertia") = false, py::arg("model") = "linear", py::arg("tracking") = true,
        py::arg("threads") = 0, py::arg("values_name") = "values",
        "Batch modal analysis of eq. (3) ('linear') or of the bicycle model (4) ('bicycle') over the "
        "values of one variable, tracked by eigenvector continuity. GIL released; the points run on "
        "`threads` threads (0: one per core), with the same result as on one.");
  m.def("stability_limit", &stability_limit_py, py::arg("p"), py::arg("u_max"), py::arg("grid") = 600,
        py::arg("rel_tol") = 1e-10,
        "The lowest speed [m/s] at which eq. (3) loses stability, with its kind and frequency. GIL released.");
  m.def("trailer_damping", &trailer_damping_py, py::arg("p"), py::arg("u"),
        "Smallest damping ratio of the trailer-mode eigenvalues of eq. (3) at speed u [m/s].");
  m.def("grid_sweep", &grid_sweep_py, py::arg("p"), py::arg("u"), py::arg("name1"), py::arg("values1"),
        py::arg("scale_inertia1"), py::arg("name2"), py::arg("values2"), py::arg("scale_inertia2"),
        py::arg("critical") = false, py::arg("u_max") = 100.0,
        "Two-variable grid of eq. (3): spectral abscissa, trailer damping and optionally the critical "
        "speed at every node. GIL released.");
}
