// Bindings: the eigenvalues-only sweeps on threads (hitchdyn/sweep_poles.hpp). The arguments are
// checked as those of the full sweeps (sweep_args.hpp); the batch runs with the GIL released, in
// chunks between which Ctrl-C is checked, each chunk on `threads` threads.
#include <algorithm>
#include <complex>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include <hitchdyn/sweep_poles.hpp>

#include "common.hpp"
#include "interrupt.hpp"
#include "sweep_args.hpp"

namespace py = pybind11;
using namespace hitchdyn;
using namespace hitchdyn::py_bind;

namespace {

int thread_count(int threads) {
  if (threads < 0 || threads > 64)
    throw py::value_error("threads = " + std::to_string(threads) + " is invalid: must be in [0, 64] (0: one per core)");
  return threads > 0 ? threads : static_cast<int>(std::max(1u, std::min(64u, std::thread::hardware_concurrency())));
}

template <int N>
py::dict poles_dict(const std::vector<Poles<N>>& ps, const std::vector<Status>& st) {
  const py::ssize_t n = static_cast<py::ssize_t>(ps.size());
  py::array_t<std::complex<double>> ev({n, py::ssize_t(N)});
  py::array_t<double> z({n, py::ssize_t(N)}), wn({n, py::ssize_t(N)}), wd({n, py::ssize_t(N)});
  py::array_t<int> status(n);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (py::ssize_t k = 0; k < n; ++k) {
    const bool ok = st[static_cast<std::size_t>(k)] == Status::Ok;
    status.mutable_data()[k] = static_cast<int>(st[static_cast<std::size_t>(k)]);
    const Poles<N>& m = ps[static_cast<std::size_t>(k)];
    for (int i = 0; i < N; ++i) {
      const py::ssize_t o = k * N + i;
      ev.mutable_data()[o] = ok ? m.eigenvalues[i] : std::complex<double>(nan, nan);
      z.mutable_data()[o] = ok ? m.damping[i] : nan;
      wn.mutable_data()[o] = ok ? m.natural_frequency[i] : nan;
      wd.mutable_data()[o] = ok ? m.damped_frequency[i] : nan;
    }
  }
  py::dict d;
  d["eigenvalues"] = ev;
  d["damping"] = z;
  d["natural_frequency"] = wn;
  d["damped_frequency"] = wd;
  d["status"] = status;
  return d;
}

py::dict pole_sweep_py(const Params<>& p, double u, const std::string& name, const py::object& values,
                       bool scale_inertia, const std::string& model, int threads, const std::string& values_name) {
  speed_arg(u);
  const Variable var = variable(name, scale_inertia, "name");
  const std::vector<double> vals = vector_arg(values, values_name.c_str());
  check_values(p, u, var, vals, values_name.c_str());
  const int nt = thread_count(threads);
  auto run = [&](auto size) {
    constexpr int N = decltype(size)::value;
    std::vector<Poles<N>> out(vals.size());
    std::vector<Status> st(vals.size(), Status::Ok);
    run_in_chunks(vals.size(), [&](std::size_t b, std::size_t e) {
      pole_sweep<N>(p, u, var, vals.data() + b, static_cast<int>(e - b), out.data() + b, st.data() + b, nt);
    }, 4096);
    return poles_dict<N>(out, st);
  };
  if (model == "linear") return run(std::integral_constant<int, 4>{});
  if (model == "bicycle") return run(std::integral_constant<int, 2>{});
  throw py::value_error("model = '" + model + "' is invalid: must be 'linear' or 'bicycle'");
}

py::dict abscissa_grid_py(const Params<>& p, double u, const std::string& name1, const py::object& values1,
                          bool scale_inertia1, const std::string& name2, const py::object& values2,
                          bool scale_inertia2, bool critical, double u_max, int threads) {
  const GridArgs g = grid_args(p, u, name1, values1, scale_inertia1, name2, values2, scale_inertia2, critical, u_max);
  const Variable &v1 = g.v1, &v2 = g.v2;
  const std::vector<double>&a = g.a, &b = g.b;
  const int nt = thread_count(threads);
  const py::ssize_t n1 = g.n1, n2 = g.n2;
  py::array_t<double> abscissa({n1, n2}), crit({critical ? n1 : py::ssize_t(0), critical ? n2 : py::ssize_t(0)});
  std::vector<Status> st(a.size() * b.size(), Status::Ok);
  double* pa = abscissa.mutable_data();
  double* pc = critical ? crit.mutable_data() : nullptr;
  run_in_chunks(a.size(), [&](std::size_t r0, std::size_t r1) {
    const std::size_t o = r0 * b.size();
    abscissa_grid(p, u, v1, a.data() + r0, static_cast<int>(r1 - r0), v2, b.data(), static_cast<int>(n2), pa + o,
                  pc != nullptr ? pc + o : nullptr, u_max, st.data() + o, nt);
  });
  py::dict d;
  d["abscissa"] = abscissa;
  if (critical) d["critical_speed"] = crit;
  d["status"] = status_grid(st, n1, n2);
  return d;
}

}  // namespace

void bind_sweep_poles(py::module_& m) {
  m.def("pole_sweep", &pole_sweep_py, py::arg("p"), py::arg("u"), py::arg("name"), py::arg("values"),
        py::arg("scale_inertia") = false, py::arg("model") = "linear", py::arg("threads") = 0,
        py::arg("values_name") = "values",
        "The poles (eigenvalues, damping, natural and damped frequency; no eigenvectors) of eq. (3) or of "
        "the bicycle model over the values of one variable, untracked, on `threads` threads (0: one per "
        "core), with the same result as on one. GIL released.");
  m.def("abscissa_grid", &abscissa_grid_py, py::arg("p"), py::arg("u"), py::arg("name1"), py::arg("values1"),
        py::arg("scale_inertia1"), py::arg("name2"), py::arg("values2"), py::arg("scale_inertia2"),
        py::arg("critical") = false, py::arg("u_max") = 100.0, py::arg("threads") = 0,
        "Two-variable grid of eq. (3) from the poles only: spectral abscissa and optionally the critical "
        "speed at every node, on `threads` threads (0: one per core). GIL released.");
}
