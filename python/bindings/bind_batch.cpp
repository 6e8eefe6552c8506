// Bindings: batched RK4 simulation of the nonlinear model (hitchdyn/batch.hpp).
#include <string>
#include <vector>

#include <pybind11/stl.h>

#include <hitchdyn/batch.hpp>

#include "common.hpp"

namespace py = pybind11;
using namespace hitchdyn;
using namespace hitchdyn::py_bind;

namespace {

BatchPath batch_path(const std::string& s) {
  if (s == "auto") return BatchPath::Auto;
  if (s == "portable") return BatchPath::Portable;
  if (s == "avx2") return BatchPath::Avx2;
  if (s == "avx512") return BatchPath::Avx512;
  throw py::value_error("path = '" + s + "' is invalid: must be one of 'auto', 'portable', 'avx2', 'avx512'");
}

// params (N ParamsData), u (N,), x0 (N, 4), t (n,), delta (N, n, 3): the batch run; per lane its status,
// rows, t_stop, crossing_row, h_max and pole; x (N, n, 4) NaN past each lane's rows.
py::dict simulate_batch_py(const std::vector<Params<>>& params, const py::object& u, const py::object& x0,
                           const py::object& t, const py::object& delta, double theta_limit, const std::string& path) {
  const py::ssize_t N = static_cast<py::ssize_t>(params.size());
  if (N < 1) throw py::value_error("params_list must hold at least one Params, got none");
  const Array ua = as_array(u, "u", {N});
  const Array xa = shaped_array(x0, "x0", {N, 4});
  const Array ta = as_array(t, "t", {-1});
  const py::ssize_t n = ta.shape(0);
  if (n < 2) throw py::value_error("t must hold at least 2 samples, got " + std::to_string(n));
  const Array da = shaped_array(delta, "delta", {N, n, 3});
  if (!(theta_limit > 0.0 && theta_limit <= kMaxHitchAngle))
    throw py::value_error("theta_limit = " + num(theta_limit) + " rad is invalid: must be in (0, " +
                          num(kMaxHitchAngle) + "] rad");
  const BatchPath bp = batch_path(path);
  if (!batch_path_available(bp))
    throw py::value_error("path = '" + path + "' is invalid: this CPU does not run it (" +
                          (bp == BatchPath::Avx2 ? "no AVX2" : "no AVX-512") + ")");
  const double* tp = ta.data();
  for (py::ssize_t k = 0; k < n; ++k) {
    if (!std::isfinite(tp[k])) throw py::value_error("t[" + std::to_string(k) + "] = " + num(tp[k]) + " s is invalid: must be finite");
    if (k > 0 && !(tp[k] > tp[k - 1]))
      throw py::value_error("t must be strictly increasing: t[" + std::to_string(k) + "] = " + num(tp[k]) +
                            " s <= t[" + std::to_string(k - 1) + "] = " + num(tp[k - 1]) + " s");
  }
  NonlinearBatch b;
  if (b.resize(static_cast<std::size_t>(N)) != Status::Ok) raise_status(Status::InvalidArgument, "simulate_batch");
  std::vector<State<>> xs(static_cast<std::size_t>(N));
  for (py::ssize_t i = 0; i < N; ++i) {
    const std::size_t li = static_cast<std::size_t>(i);
    const double ui = ua.data()[i];
    NonlinearModel<> m;
    Check c;
    const Status s = m.init(params[li], ui, &c);
    if (!c) {
      if (c.field == Field::u) raise_check(c, "u[" + std::to_string(i) + "]: ");
      raise_check(c, "params_list[" + std::to_string(i) + "]: ");
    }
    if (s != Status::Ok)
      raise_status(s, "simulate_batch: model setup of params_list[" + std::to_string(i) + "] at u[" +
                          std::to_string(i) + "] (parameters valid but too extreme for double precision)");
    (void)b.set_model(li, m);
    const double* xi = xa.data() + 4 * i;
    xs[li] = State<>(xi[0], xi[1], xi[2], xi[3]);
  }
  std::vector<BatchRun::Guard> guards(static_cast<std::size_t>(N));
  std::vector<SimResult> res(static_cast<std::size_t>(N));
  py::array_t<double> X({N, n, py::ssize_t(4)});
  double* xo = X.mutable_data();
  std::fill(xo, xo + N * n * 4, std::numeric_limits<double>::quiet_NaN());
  SimOptions<double> opt;
  opt.theta_limit = theta_limit;
  Status s;
  {
    py::gil_scoped_release nogil;
    s = BatchRun::simulate(b, guards.data(), xs.data(), tp, static_cast<std::size_t>(n), da.data(), xo, res.data(),
                           opt, bp);
  }
  if (s != Status::Ok) raise_status(s, "simulate_batch");
  py::array_t<std::int32_t> status(N);
  py::array_t<std::int64_t> rows(N);
  py::array_t<double> t_stop(N), h_max(N);
  py::array_t<bool> crossing(N);
  py::array_t<std::complex<double>> pole(N);
  for (py::ssize_t i = 0; i < N; ++i) {
    const SimResult& r = res[static_cast<std::size_t>(i)];
    status.mutable_data()[i] = static_cast<std::int32_t>(r.status);
    rows.mutable_data()[i] = static_cast<std::int64_t>(r.rows);
    t_stop.mutable_data()[i] = r.rows > 0 ? r.t_stop : std::numeric_limits<double>::quiet_NaN();
    h_max.mutable_data()[i] = r.h_max;
    crossing.mutable_data()[i] = r.crossing_row;
    pole.mutable_data()[i] = r.pole;
  }
  py::dict out;
  out["x"] = X;
  out["status"] = status;
  out["rows"] = rows;
  out["t_stop"] = t_stop;
  out["crossing_row"] = crossing;
  out["h_max"] = h_max;
  out["pole"] = pole;
  return out;
}

py::list batch_paths_py() {
  py::list l;
  const std::pair<const char*, BatchPath> all[] = {
      {"portable", BatchPath::Portable}, {"avx2", BatchPath::Avx2}, {"avx512", BatchPath::Avx512}};
  for (const auto& [name, p] : all)
    if (batch_path_available(p)) l.append(name);
  return l;
}

}  // namespace

void bind_batch(py::module_& m) {
  m.def("simulate_batch", &simulate_batch_py, py::arg("params"), py::arg("u"), py::arg("x0"), py::arg("t"),
        py::arg("delta"), py::arg("theta_limit") = kMaxHitchAngle, py::arg("path") = "auto",
        "RK4 runs of the nonlinear model for N lanes on one time grid, stepped together (SIMD across "
        "lanes); per lane its status, rows, t_stop, crossing_row, h_max and pole. GIL released.");
  m.def("batch_paths", &batch_paths_py, "The compiled paths of simulate_batch this CPU runs ('portable' always).");
}
