// posebench._core: the search core (search/index.h, search/registry.h) and the database reader
// (datasets_tools/database.h) for Python, with every registered method: ours and the peers
// (bench/peers, linked into the module). posebench/__init__.py re-exports it; docs/python.md is the
// user's reference, and the docstrings below are what help() shows.
//
// Arrays: a float32 C-contiguous (n, d) array is used in place (no copy); any other floating array
//         is copied once into float32 C order; integer, bool, complex and object arrays are a
//         TypeError (a silent cast of ids or labels to features would be a wrong answer, not an error).
// Lifetime: build(X) and load(path, X) copy X by default (as hnswlib and FAISS do), so writing into X
//         afterwards cannot change an answer; copy=False borrows X instead (the core keeps a
//         non-owning view, search/index.h): the index keeps a reference to it (Index.base), and the
//         caller must not write into it while the index is used. The index's own copy is read-only.
// Sizes: search() refuses, before allocating, an answer larger than the CLI and the harness allow
//         (bench::kMaxResultBytes of ids and distances), so k = 10**9 is an error, not 12 GB.
// Threads: build() and search() release the GIL. A shared mutex per Index lets searches run
//         concurrently from several Python threads and makes build() wait for them (and they for it),
//         since the core's build() is not thread-safe.
// Streams: Index.open_stream gives a Stream (search/index.h StreamSearch) that keeps its Index alive.
//         The core's stream borrows the index and its base, so a later build() of the index makes the
//         stream refuse every call (a generation count, checked under the index's lock) instead of
//         reading a base that may be gone. A Stream's own mutex serializes calls from several threads.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <memory>
#include <mutex>
#include <shared_mutex>
#include <string>

#include "datasets_tools/database.h"
#include "bench/harness/config.h"  // kMaxResultBytes only (header-only constant)
#include "datasets_tools/errors.h"
#include "search/registry.h"
#include "search/simd.h"

namespace py = pybind11;
namespace ps = posebench::search;

namespace {

using FloatArray = py::array_t<float, py::array::c_style>;

// The float32 C-contiguous (rows, cols) array to hand to the core: `obj` itself when it already is
// one, else one converted copy. `what` names the argument in errors.
FloatArray as_matrix(const py::handle& obj, const char* what) {
  if (!py::isinstance<py::array>(obj))
    throw py::type_error(std::string(what) + " must be a numpy array of floats, got " +
                         std::string(py::str(obj.get_type().attr("__name__"))));
  auto arr = py::reinterpret_borrow<py::array>(obj);
  const char kind = arr.dtype().kind();
  if (kind != 'f')
    throw py::type_error(std::string(what) + " must hold floating-point values, got dtype " +
                         std::string(py::str(arr.dtype())) + " (convert explicitly, e.g. X.astype(np.float32))");
  if (arr.ndim() != 2)
    throw ps::SearchError(std::string(what) + " must be 2-D (rows, dim), got " + std::to_string(arr.ndim()) +
                          "-D array");
  if (py::isinstance<FloatArray>(arr)) return py::reinterpret_borrow<FloatArray>(arr);  // no copy
  // float64, float16, byte-swapped, strided, Fortran order: one copy.
  auto copy = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(arr);
  if (!copy) throw py::error_already_set();
  return py::reinterpret_borrow<FloatArray>(copy);
}

ps::MatrixView view_of(const FloatArray& a) { return {a.data(), a.shape(0), a.shape(1)}; }

// The base an index keeps: with copy, an array of its own (made read-only, so idx.base cannot be
// written into either); without, as_matrix's (X itself when it is float32 C-contiguous).
FloatArray base_of(const py::handle& x, bool copy) {
  FloatArray a = as_matrix(x, "X");
  if (copy && a.ptr() == x.ptr()) a = FloatArray(std::vector<py::ssize_t>{a.shape(0), a.shape(1)}, a.data());
  if (copy) a.attr("flags").attr("writeable") = false;
  return a;
}

// Refuses an answer (m x k ids and distances) over the limit the CLI and the harness apply, before
// allocating it: k > n is legal and pads, but k = 10**9 must be a clear error.
void check_answer_size(py::ssize_t m, int k) {
  constexpr std::uint64_t per = sizeof(std::int64_t) + sizeof(float);
  std::uint64_t cells = 0;
  const bool overflow = __builtin_mul_overflow(static_cast<std::uint64_t>(m), static_cast<std::uint64_t>(k), &cells);
  if (overflow || cells > posebench::bench::kMaxResultBytes / per) {
    const std::uint64_t max_k = m > 0 ? posebench::bench::kMaxResultBytes / per / static_cast<std::uint64_t>(m) : 0;
    throw ps::SearchError("k = " + std::to_string(k) + " for m = " + std::to_string(m) + " queries needs " +
                          (overflow ? std::string("more than 2^64") : std::to_string(cells * per)) + " bytes of result ids and distances (12 per neighbour), over the limit of " +
                          std::to_string(posebench::bench::kMaxResultBytes) + " bytes; k > n is allowed (the tail is padded with -1), "
                          "but with " + std::to_string(m) + " queries k may be at most " + std::to_string(max_k));
  }
}

// The (m, k) ids and distances a search or a stream run fills.
struct Answers {
  Answers(py::ssize_t m, int k) : ids({m, static_cast<py::ssize_t>(k)}), dists({m, static_cast<py::ssize_t>(k)}) {}
  py::array_t<std::int64_t> ids;
  py::array_t<float> dists;
  py::tuple tuple() const { return py::make_tuple(ids, dists); }
};

std::string param_value_text(const py::handle& v) {
  if (py::isinstance<py::bool_>(v)) throw py::type_error("query parameter values must be numbers or strings, got bool");
  if (py::isinstance<py::str>(v)) return v.cast<std::string>();
  if (py::isinstance<py::int_>(v)) return std::string(py::str(v));
  if (py::isinstance<py::float_>(v)) return ps::param_text(v.cast<double>());  // the registry's spelling
  throw py::type_error("query parameter values must be numbers or strings, got " +
                       std::string(py::str(v.get_type().attr("__name__"))));
}

class PyIndex {
 public:
  explicit PyIndex(const std::string& spec) : parsed_(ps::parse_spec(spec)), index_(ps::make_index(spec)) {
    spec_params_ = index_->make_query_params(parsed_.query);  // query parameters written in the spec
  }

  /// Index.load(path, X): a saved index (search/saved.h) over X, which it keeps like build() does.
  static std::unique_ptr<PyIndex> load(const std::filesystem::path& path, const py::handle& x, bool copy) {
    FloatArray base = base_of(x, copy);
    std::unique_ptr<ps::Index> index;
    {
      py::gil_scoped_release nogil;
      index = ps::Index::load(path.string(), view_of(base));
    }
    auto out = std::unique_ptr<PyIndex>(new PyIndex(std::move(index)));
    out->base_ = base;
    return out;
  }

  void save(const std::filesystem::path& path) const {
    py::gil_scoped_release nogil;
    std::shared_lock lock(mutex_);
    if (!built_)
      throw ps::SearchError("cannot save index '" + index_->spec() + "' to '" + path.string() + "': it is not built");
    index_->save(path.string());
  }

  void build(const py::handle& x, bool copy) {
    FloatArray base = base_of(x, copy);
    std::uint64_t mine = 0;
    {
      py::gil_scoped_release nogil;
      std::unique_lock lock(mutex_);
      built_ = false;
      mine = ++generation_;  // streams opened before refuse from now on
      index_->build(view_of(base));
      built_ = true;
    }
    // The index's view points into `base`: keep it alive with the index, unless another thread has
    // built since (its build owns the view now and keeps its own base). Checked and set under the
    // lock, taken with the GIL held: a build waiting for the lock holds no GIL, so neither waits on
    // the other. Setting it unconditionally after the unlock let a slower thread keep its own array
    // while the index searched another thread's, freed.
    std::shared_lock lock(mutex_);
    if (generation_ == mine) base_ = base;
  }

  py::tuple search(const py::handle& q, int k, const py::object& params) const {
    if (k <= 0) throw ps::SearchError("k must be at least 1, got " + std::to_string(k));
    FloatArray queries = as_matrix(q, "Q");
    check_answer_size(queries.shape(0), k);
    std::unique_ptr<ps::QueryParams> call_params = call_params_of(params);
    const ps::QueryParams* use = call_params ? call_params.get() : spec_params_.get();
    Answers out(queries.shape(0), k);
    std::int64_t* ip = out.ids.mutable_data();
    float* dp = out.dists.mutable_data();
    {
      py::gil_scoped_release nogil;
      std::shared_lock lock(mutex_);
      if (!built_) throw ps::SearchError("index '" + index_->spec() + "' is not built: call build(X) first");
      index_->search(view_of(queries), k, ip, dp, use, nullptr);
    }
    return out.tuple();
  }

  std::string spec() const { return index_->spec(); }
  py::dict query_params() const { return py::cast(parsed_.query); }
  bool exact() const { return ps::is_exact(parsed_); }
  py::object base() const { return base_; }
  std::int64_t size() const {
    std::shared_lock lock(mutex_);
    return built_ ? index_->size() : 0;
  }
  std::int64_t dim() const {
    std::shared_lock lock(mutex_);
    return built_ ? index_->dim() : 0;
  }
  std::size_t memory_bytes() const {
    std::shared_lock lock(mutex_);
    return built_ ? index_->memory_bytes() : 0;
  }

  // For Stream: the core index, its lock, and how many times it has been built.
  const ps::Index& core() const { return *index_; }
  std::shared_mutex& mutex() const { return mutex_; }
  std::uint64_t generation() const { return generation_; }
  bool built() const { return built_; }
  const ps::QueryParams* spec_params() const { return spec_params_.get(); }

  // A call's params (a dict overriding the spec's query parameters), or null for the spec's own.
  std::unique_ptr<ps::QueryParams> call_params_of(const py::object& params) const {
    if (params.is_none()) return nullptr;
    if (!py::isinstance<py::dict>(params))
      throw py::type_error("params must be a dict of query parameters, e.g. {\"eps\": 0.2}, or None");
    ps::ParamMap merged = parsed_.query;  // the spec's query parameters, overridden by the call's
    for (auto item : params.cast<py::dict>()) merged[item.first.cast<std::string>()] = param_value_text(item.second);
    return index_->make_query_params(merged);
  }

 private:
  explicit PyIndex(std::unique_ptr<ps::Index> loaded)
      : parsed_(ps::parse_spec(loaded->spec())), index_(std::move(loaded)), built_(true) {
    spec_params_ = index_->make_query_params(parsed_.query);
  }

  ps::ParsedSpec parsed_;
  std::unique_ptr<ps::Index> index_;
  std::unique_ptr<ps::QueryParams> spec_params_;
  py::object base_ = py::none();
  bool built_ = false;
  std::uint64_t generation_ = 0;
  mutable std::shared_mutex mutex_;
};

// Index.open_stream(k, params=None) -> Stream: time-ordered queries answered one at a time (or a whole
// array of streams in one call, run()), warm-started where the method has a warm start, with exactly
// search()'s answers wherever the method is exact (docs/streams.md).
class PyStream {
 public:
  PyStream(const PyIndex& index, int k, const py::object& params) : index_(index), k_(k) {
    params_ = index.call_params_of(params);
    const ps::QueryParams* use = params_ ? params_.get() : index.spec_params();
    py::gil_scoped_release nogil;  // the first warm stream of an index builds the shared bounds
    std::shared_lock lock(index.mutex());
    if (!index.built()) throw ps::SearchError("index '" + index.spec() + "' is not built: call build(X) first");
    generation_ = index.generation();
    dim_ = index.core().dim();
    stream_ = index.core().open_stream(k, use);
  }

  // One query: a 1-D array of dim floats -> (ids (k,), dists (k,)).
  py::tuple next(const py::handle& q) {
    FloatArray row = as_matrix(as_row(q), "q");
    const std::vector<py::ssize_t> shape{static_cast<py::ssize_t>(k_)};  // (k,): a bare count would broadcast
    py::array_t<std::int64_t> ids(shape);
    py::array_t<float> dists(shape);
    {
      py::gil_scoped_release nogil;
      std::lock_guard own(mutex_);
      std::shared_lock lock(index_.mutex());
      check_current();
      ps::SearchStats st;
      stream_->next(row.data(), ids.mutable_data(), dists.mutable_data(), &st);
      count(st, 1);
    }
    return py::make_tuple(ids, dists);
  }

  // Many queries: Q (n, dim), rows in time order; `starts` (1-D integers, starts[0] = 0, increasing,
  // each < n) where each stream starts (reset there); default one stream. -> (ids (n, k), dists (n, k)).
  py::tuple run(const py::handle& q, const py::object& starts) {
    FloatArray queries = as_matrix(q, "Q");
    const py::ssize_t n = queries.shape(0);
    check_answer_size(n, k_);
    if (queries.shape(1) != dim_)
      throw ps::SearchError("Q has " + std::to_string(queries.shape(1)) + " columns, the index " + std::to_string(dim_));
    std::vector<std::int64_t> at = starts_of(starts, n);
    Answers out(n, k_);
    std::int64_t* ip = out.ids.mutable_data();
    float* dp = out.dists.mutable_data();
    {
      py::gil_scoped_release nogil;
      std::lock_guard own(mutex_);
      std::shared_lock lock(index_.mutex());
      check_current();
      ps::SearchStats st;
      std::size_t next_start = 0;
      for (py::ssize_t i = 0; i < n; ++i) {
        if (next_start < at.size() && at[next_start] == i) {
          stream_->reset();
          ++next_start;
        }
        try {
          stream_->next(queries.data() + i * dim_, ip + i * k_, dp + i * k_, &st);
        } catch (const ps::SearchError& e) {
          count(st, static_cast<std::uint64_t>(i));
          throw ps::SearchError("Q row " + std::to_string(i) + ": " + e.what());
        }
      }
      count(st, static_cast<std::uint64_t>(n));
    }
    return out.tuple();
  }

  void reset() {
    std::lock_guard own(mutex_);
    std::shared_lock lock(index_.mutex());
    check_current();
    stream_->reset();
  }

  std::uint64_t queries() const { return queries_; }
  std::uint64_t warm_queries() const { return warm_; }
  int k() const { return k_; }

 private:
  // q as a (1, dim) matrix: a 1-D array of dim values (a (1, dim) array is accepted too).
  py::object as_row(const py::handle& q) const {
    if (!py::isinstance<py::array>(q)) return py::reinterpret_borrow<py::object>(q);  // as_matrix says what is wrong
    auto arr = py::reinterpret_borrow<py::array>(q);
    if (arr.ndim() == 2 && arr.shape(0) == 1 && arr.shape(1) == dim_) return arr;
    if (arr.ndim() != 1 || arr.shape(0) != dim_)
      throw ps::SearchError("q must be one pose: a 1-D array of " + std::to_string(dim_) + " values, got shape " +
                            std::string(py::str(arr.attr("shape"))));
    return arr.attr("reshape")(1, dim_);
  }

  static std::vector<std::int64_t> starts_of(const py::object& starts, py::ssize_t n) {
    if (starts.is_none()) return {0};
    if (!py::isinstance<py::array>(starts) || py::reinterpret_borrow<py::array>(starts).dtype().kind() != 'i' ||
        py::reinterpret_borrow<py::array>(starts).ndim() != 1)
      throw py::type_error("starts must be a 1-D numpy array of integers (row offsets where each stream starts), or None");
    auto a = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>::ensure(starts);
    std::vector<std::int64_t> out(a.data(), a.data() + a.size());
    for (std::size_t i = 0; i < out.size(); ++i) {
      const bool ok = i == 0 ? out[i] == 0 : out[i] > out[i - 1];
      if (!ok || out[i] >= n)
        throw ps::SearchError("starts[" + std::to_string(i) + "] = " + std::to_string(out[i]) +
                              ": starts must begin at 0, increase strictly and stay below the " + std::to_string(n) +
                              " rows of Q");
    }
    if (out.empty() && n > 0) throw ps::SearchError("starts is empty: it must begin at 0");
    return out;
  }

  void check_current() const {
    if (!index_.built() || index_.generation() != generation_)
      throw ps::SearchError("index '" + index_.spec() + "' was built again after this stream was opened: open a new stream");
  }

  void count(const ps::SearchStats& st, std::uint64_t n) {
    queries_ += n;
    warm_ += st.warm_queries;
  }

  const PyIndex& index_;
  int k_;
  std::unique_ptr<ps::QueryParams> params_;
  std::uint64_t generation_ = 0;
  std::int64_t dim_ = 0;
  std::unique_ptr<ps::StreamSearch> stream_;
  std::mutex mutex_;
  std::uint64_t queries_ = 0, warm_ = 0;
};

const char* exact_name(ps::MethodTraits::Exact e) {
  switch (e) {
    case ps::MethodTraits::Exact::Always: return "always";
    case ps::MethodTraits::Exact::WhenParam: return "when_param";
    case ps::MethodTraits::Exact::Never: break;
  }
  return "never";
}

const char* bound_name(ps::MethodTraits::Bound b) {
  switch (b) {
    case ps::MethodTraits::Bound::TrueRatio: return "true_ratio";
    case ps::MethodTraits::Bound::SquaredRatio: return "squared_ratio";
    case ps::MethodTraits::Bound::None: break;
  }
  return "none";
}

py::list methods() {
  py::list out;
  for (const ps::MethodInfo& m : ps::registered_methods()) {
    py::list params;
    for (const ps::ParamInfo& p : m.params)
      params.append(py::dict(py::arg("name") = p.name, py::arg("default") = p.default_value,
                             py::arg("kind") = p.kind == ps::ParamInfo::Kind::Build ? "build" : "query",
                             py::arg("help") = p.help));
    const ps::MethodTraits& t = m.traits;
    py::dict traits(py::arg("exact") = exact_name(t.exact), py::arg("exact_param") = t.exact_param,
                    py::arg("exact_value") = t.exact_value, py::arg("bound") = bound_name(t.bound),
                    py::arg("bound_param") = t.bound_param, py::arg("guarantee") = t.guarantee,
                    py::arg("examples") = t.examples);
    out.append(py::dict(py::arg("name") = m.name, py::arg("library") = m.library,
                        py::arg("description") = m.description, py::arg("params") = params,
                        py::arg("traits") = traits));
  }
  return out;
}

// Hands an Array2D's buffer to numpy without a copy: the array owns the moved vector via a capsule.
template <typename T>
py::array to_numpy(posebench::data::Array2D<T>&& a) {
  auto* held = new std::vector<T>(std::move(a.data));
  py::capsule owner(held, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  return py::array_t<T>({static_cast<py::ssize_t>(a.rows), static_cast<py::ssize_t>(a.cols)}, held->data(), owner);
}

py::object json_to_py(const nlohmann::json& j) { return py::module_::import("json").attr("loads")(j.dump()); }

py::dict load_database(const std::filesystem::path& path, bool with_queries) {
  posebench::data::PoseDatabase db;
  {
    py::gil_scoped_release nogil;
    db = posebench::data::load_database(path.string(), with_queries);
  }
  py::dict queries;
  for (auto& [name, set] : db.query_sets)
    queries[py::str(name)] = py::dict(py::arg("queries") = to_numpy(std::move(set.queries)),
                                      py::arg("frames") = to_numpy(std::move(set.frames)),
                                      py::arg("gt_ids") = to_numpy(std::move(set.gt_ids)),
                                      py::arg("gt_dists") = to_numpy(std::move(set.gt_dists)),
                                      py::arg("meta") = json_to_py(set.meta));
  return py::dict(py::arg("features") = to_numpy(std::move(db.features)),
                  py::arg("frames") = to_numpy(std::move(db.frames)), py::arg("manifest") = json_to_py(db.manifest),
                  py::arg("queries") = queries, py::arg("path") = db.path);
}

}  // namespace

// `Index.__new__(Index)` (and the same for Stream) makes a Python object whose C++ part was never
// constructed, and pybind11 then hands a method a pointer to fresh uninitialised memory as self (it
// allocates the value lazily on first use). So every method takes its self as Constructed<C>, whose
// caster checks that the object's holder was constructed (by __init__ or a factory) and raises TypeError
// otherwise; the signature still names the class.
template <class C>
struct Constructed {
  C* self = nullptr;
};

template <class C>
constexpr const char* type_name();
template <>
constexpr const char* type_name<PyIndex>() { return "Index"; }
template <>
constexpr const char* type_name<PyStream>() { return "Stream"; }

namespace pybind11::detail {
template <class C>
struct type_caster<Constructed<C>> {
  using Class = std::remove_const_t<C>;
  PYBIND11_TYPE_CASTER(Constructed<C>, make_caster<Class>::name);
  bool load(handle src, bool) {
    if (!isinstance<Class>(src)) return false;
    const std::string type = type_name<Class>();
    auto* inst = reinterpret_cast<instance*>(src.ptr());
    value_and_holder vh = inst->get_value_and_holder(get_type_info(typeid(Class)), /*throw_if_missing=*/false);
    if (!vh || !vh.holder_constructed())
      throw type_error("this posebench." + type + " was never initialised (made with " + type +
                       ".__new__ without __init__): create it with posebench." + type + "(...)" +
                       (type == "Index" ? " or Index.load(...)" : ""));
    value.self = vh.template value_ptr<Class>();
    return true;
  }
  static handle cast(const Constructed<C>&, return_value_policy, handle) {
    throw cast_error("Constructed<> is an argument type only");
  }
};
}  // namespace pybind11::detail

template <class R, class C, class... A>
auto checked(R (C::*f)(A...)) {
  return [f](Constructed<C> self, A... a) -> R { return (self.self->*f)(std::forward<A>(a)...); };
}
template <class R, class C, class... A>
auto checked(R (C::*f)(A...) const) {
  return [f](Constructed<const C> self, A... a) -> R { return (self.self->*f)(std::forward<A>(a)...); };
}

PYBIND11_MODULE(_core, m) {
  m.doc() = "posebench._core: the search core's methods (ours and the peers), streams and the database reader; "
            "import them from posebench (docs/python.md).";
  m.attr("__version__") = POSEBENCH_VERSION;
  // SearchError is a ValueError: every one is bad input (spec, parameter, shape, NaN), with the core's message.
  auto search_error = py::register_exception<ps::SearchError>(m, "SearchError", PyExc_ValueError);
  search_error.attr("__doc__") = "Bad input to the search core (spec, parameter, shape, NaN, k): a ValueError "
                                 "with the message posebench's CLI prints.";
  auto data_error = py::register_exception<posebench::data::DataError>(m, "DataError", PyExc_ValueError);
  data_error.attr("__doc__") = "A database folder that is missing, unreadable or inconsistent: a ValueError naming the file.";

  // Stream first, so that Index.open_stream's signature names it.
  py::class_<PyStream> stream(m, "Stream", R"doc(A stream of time-ordered queries over one index (Index.open_stream).

Warm-started from the previous answer by kdtree and bbd(eps=0), answered cold by the other methods;
an exact method's answers are always those of Index.search. A later Index.build makes every call
raise SearchError (open a new stream). Calls from several threads are serialized: use one stream
per thread to run them at once.)doc");
  py::class_<PyIndex> index(m, "Index", R"doc(Index(spec): a k-nearest-neighbour index of one registered method.

spec is a spec string as `posebench search` takes it: "kdtree(leaf=16)", "bbd(eps=0.2)",
"hnswlib(M=16)", "faiss-ivf", ... (posebench.methods() lists every method, ours and the peers,
with their parameters). Query parameters in the spec are in force for every search unless a
call's params override them. An unknown method or parameter raises SearchError.)doc");
  index
      .def(py::init<const std::string&>(), py::arg("spec"), "Creates an unbuilt index of the method `spec` names.")
      .def("build", checked(&PyIndex::build), py::arg("X"), py::kw_only(), py::arg("copy") = true,
           R"doc(Builds the index over X, an (n, d) floating-point numpy array (float32 is used as is,
other float dtypes are converted; integer, bool and object arrays raise TypeError).

copy=True (the default) keeps a read-only copy of X, so writing into X afterwards changes no answer.
copy=False borrows X when it is float32 C-contiguous (no copy, no extra memory): the index then keeps
a reference to it (Index.base) and reads it at every search, so X must not be written into while
the index is used. Releases the GIL; waits for searches in flight.)doc")
      .def("search", checked(&PyIndex::search), py::arg("Q"), py::arg("k"), py::arg("params") = py::none(),
           R"doc(The k nearest neighbours of each row of Q, an (m, d) floating-point array.

Returns (ids, dists): (m, k) int64 base row ids and (m, k) float32 true Euclidean distances, ascending;
when k exceeds the base's size the tail is padded with -1 and +inf. params (a dict such as {"eps": 0.2}
or {"threads": 1}) overrides the spec's query parameters for this call. k must be at least 1, and an
answer may hold at most the CLI's limit of result bytes (m * k * 12): a larger k raises SearchError
naming the largest k that fits. Releases the GIL; several threads may search one index at once.)doc")
      .def_static("load", &PyIndex::load, py::arg("path"), py::arg("X"), py::kw_only(), py::arg("copy") = true,
                  R"doc(Reads an index saved by Index.save over the base X it was built over (checked: shape
and checksum). copy as in build(). Raises SearchError naming the file for every problem.)doc")
      .def("save", checked(&PyIndex::save), py::arg("path"),
           "Writes the built index (without its base) to path; raises SearchError for a method with no save/load.")
      .def("__len__", checked(&PyIndex::size), "Points in the base (0 before build).")
      .def_property_readonly("spec", checked(&PyIndex::spec), "The canonical spec string of the index.")
      .def_property_readonly("query_params", checked(&PyIndex::query_params), "The query parameters the spec sets (a dict of strings).")
      .def_property_readonly("exact", checked(&PyIndex::exact), "True when the spec's method and parameters answer exactly.")
      .def_property_readonly("base", checked(&PyIndex::base),
                             "The array the index reads: its own read-only copy, or X itself after build(X, copy=False); None before build.")
      .def_property_readonly("size", checked(&PyIndex::size), "Points in the base (0 before build); len(index) too.")
      .def_property_readonly("dim", checked(&PyIndex::dim), "Dimension of the base (0 before build).")
      .def_property_readonly("memory_bytes", checked(&PyIndex::memory_bytes), "Bytes the index holds besides the base.")
      .def(
          "open_stream",
          [](Constructed<const PyIndex> i, int k, const py::object& params) {
            return std::make_unique<PyStream>(*i.self, k, params);
          },
          py::arg("k"), py::arg("params") = py::none(), py::keep_alive<0, 1>(),
          "Opens a Stream answering k neighbours per query (k at most the base's size), with params as in search().")
      .def("__repr__", [](const py::handle& i) {
        try {
          return "posebench.Index('" + i.cast<Constructed<const PyIndex>>().self->spec() + "')";
        } catch (const py::type_error&) {
          return std::string("posebench.Index(<not initialised>)");
        }
      });

  stream
      .def("next", checked(&PyStream::next), py::arg("q"),
           "Answers one pose q (a 1-D array of d values): returns (ids (k,), dists (k,)).")
      .def("run", checked(&PyStream::run), py::arg("Q"), py::arg("starts") = py::none(),
           R"doc(Answers every row of Q (n, d) in order, with the GIL released, resetting the stream at each
row offset in starts (1-D integers from 0, strictly increasing; default: one stream). Returns
(ids (n, k), dists (n, k)).)doc")
      .def("reset", checked(&PyStream::reset), "Starts a new stream: the next query is answered cold.")
      .def_property_readonly("k", checked(&PyStream::k), "Neighbours per query.")
      .def_property_readonly("queries", checked(&PyStream::queries), "Queries answered so far.")
      .def_property_readonly("warm_queries", checked(&PyStream::warm_queries), "Queries answered from the previous answer's bounds.")
      .def("__repr__", [](const py::handle& s) {
        try {
          return "<posebench.Stream k=" + std::to_string(s.cast<Constructed<const PyStream>>().self->k()) + ">";
        } catch (const py::type_error&) {
          return std::string("<posebench.Stream not initialised>");
        }
      });

  m.def("methods", &methods,
        R"doc(Every registered method, ours and the peers: a list of dicts with name, library, description,
params (name, default, kind "build" or "query", help) and traits (exact, bound, guarantee, examples).)doc");
  m.def("load_database", &load_database, py::arg("path"), py::arg("with_queries") = true,
        "Reads a database folder (posebench.load_database wraps this into a Database).");
  m.def("simd_level", [] { return std::string(ps::simd::name(ps::simd::level())); },
        "The distance kernels' SIMD path in use: \"avx512\", \"avx2\" or \"scalar\" (POSEBENCH_SIMD forces one).");
}
