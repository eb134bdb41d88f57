// The one interface every pose-search method implements (ours and, through adapters in bench/peers,
// the peer libraries'). Modelled on faiss::Index: batch search over row-major matrices, per-call query
// parameters in a small subclass, results padded with id -1 and +inf distance.
//
// Shapes: a matrix is row-major, rows × cols float32; component j of row i is data[i * cols + j].
// Units: pose features are metres (or metre-weighted). Distances returned by search() are TRUE
//        Euclidean distances, never squared. A method may use squared distances inside (say so there).
// Lifetime: build() keeps a non-owning view of the base; the caller keeps the base alive and
//           unchanged for as long as the index is used.
// Threads: build() is not thread-safe. search() is const and may be called from several threads at
//          once on one built index; all per-call state lives on the stack or in the caller's buffers.
// Streams: open_stream() gives a stateful, single-threaded answerer of time-ordered queries next to the
//          stateless search() (StreamSearch below; docs/streams.md).
// Saving: save() writes a built index to a file without its base; load() reads it back over the same
//         base, borrowed as build() borrows it (file format and errors: search/saved.h).
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>

namespace posebench::search {

/// A non-owning row-major view of an n × d float32 matrix.
struct MatrixView {
  const float* data = nullptr;
  std::int64_t rows = 0;
  std::int64_t cols = 0;

  const float* row(std::int64_t i) const { return data + i * cols; }
};

class CostTrace;  // search/cost.h

/// Per-call counters, summed over the batch. Passed as an out-parameter so indexes stay const.
struct SearchStats {
  std::uint64_t dist_evals = 0;     ///< full-dimensional (or sub-space, for composites) distance evaluations
  std::uint64_t nodes_visited = 0;  ///< tree nodes / hash buckets / graph nodes touched
  std::uint64_t candidates = 0;     ///< candidates re-ranked (LSH, composites)
  double combine_seconds = 0.0;     ///< composites only: wall time of the combine step, timed apart
  std::uint64_t warm_queries = 0;   ///< streams only: queries answered from the warm state, no tree walk
  /// Lower bounds computed: one per node, cell, bucket or block bound and one per point whose filter
  /// bound (a partial distance) was formed, whether or not it pruned (docs/search.md, "Cost counters").
  std::uint64_t bound_evals = 0;
  /// Cost pass only (search/cost.h): when set, the call records the cache lines it reads into it.
  /// Honoured by calls that run on one thread (a batch split over threads records nothing); never
  /// summed by operator+=. nullptr (the default, and every timed call) records nothing.
  CostTrace* trace = nullptr;

  SearchStats& operator+=(const SearchStats& o) {
    dist_evals += o.dist_evals;
    nodes_visited += o.nodes_visited;
    candidates += o.candidates;
    combine_seconds += o.combine_seconds;
    warm_queries += o.warm_queries;
    bound_evals += o.bound_evals;
    return *this;
  }
};

/// Key/value parameters parsed from a spec string such as "lsh(tables=16,bits=12)".
using ParamMap = std::map<std::string, std::string>;

/// Base of every method's query-time knobs (e.g. bbd's eps, lsh's probes). Built once, validated,
/// by Index::make_query_params, then passed to any number of search() calls: no string parsing on the
/// hot path. nullptr passed to search() means the method's defaults.
struct QueryParams {
  virtual ~QueryParams() = default;
};

/// Thrown for every bad input (NaN, wrong dimensions, k <= 0, unknown spec or parameter...).
/// The message names the problem and where it was found.
class SearchError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

constexpr std::int64_t kNoId = -1;
constexpr float kNoDistance = std::numeric_limits<float>::infinity();

class Index;
class IndexWriter;
class IndexReader;

/// A stream of time-ordered queries answered one at a time, which may keep state between them (the
/// previous answer, bounds over the base) to answer a query near the previous one faster.
/// Contract:
/// - Lifetime: the stream borrows its index (and so the index's base); both must outlive it and stay
///   unchanged (no build()) while it is used.
/// - Threads: a stream is NOT thread-safe; use one per thread. Several streams on one index may run
///   on different threads at once (the index is only read).
/// - Results: next() writes exactly what index.search() would write for that query with the same k and
///   params (ids, true distances, tie order) wherever the method is exact; where it is approximate it
///   keeps the method's guarantee. Query order affects speed, never results of exact methods.
/// - Errors: a bad query (NaN, inf, out of range) throws SearchError and leaves the stream usable (it
///   restarts cold at the next query).
class StreamSearch {
 public:
  virtual ~StreamSearch() = default;
  /// Answers one query of index.dim() floats: k ids and k true distances ascending (ids[0..k),
  /// dists[0..k)). `stats` may be nullptr; counters are added to it (warm_queries counts queries
  /// answered from the warm state).
  virtual void next(const float* query, std::int64_t* ids, float* dists, SearchStats* stats = nullptr) = 0;
  /// Forgets the state: the next query starts a new stream (answered cold).
  virtual void reset() = 0;
};

/// Stream options that are not the method's query parameters.
struct StreamOptions {
  bool warm = true;  ///< false: every query answered cold (the same-run baseline)
  /// Warm methods: keep per-stream lower bounds over the whole base (docs/streams.md), so a query
  /// measures only what may have come within its k-th distance. false: every warm query walks the
  /// tree instead, pruned from the start by the seeds' k-th distance.
  bool kinetic = true;
};

class Index {
 public:
  virtual ~Index() = default;

  /// Canonical spec of this index with its build parameters, e.g. "kdtree(leaf=8)".
  virtual std::string spec() const = 0;

  /// Builds over `base` (see Lifetime above). Throws SearchError on an empty base, NaN/inf values.
  virtual void build(MatrixView base) = 0;

  /// Batch k-NN search. For each of the m = queries.rows queries writes k ids (into ids[q * k ...])
  /// and k true Euclidean distances (dists[q * k ...]) in ascending order of distance; when k exceeds
  /// the number of points, the tail is padded with kNoId and kNoDistance.
  /// `params` comes from this index's make_query_params (nullptr: defaults); `stats` may be nullptr.
  /// Throws SearchError if queries.cols differs from the base, k <= 0, or a query holds NaN/inf.
  virtual void search(MatrixView queries, int k, std::int64_t* ids, float* dists,
                      const QueryParams* params = nullptr, SearchStats* stats = nullptr) const = 0;

  /// Opens a stream of queries (see StreamSearch), k neighbours each, with `params` from
  /// make_query_params (nullptr: defaults; kept by pointer: it must outlive the stream too). Throws
  /// SearchError before build(), for k <= 0, or for k larger than the base (a stream's answers are
  /// never padded). Methods without a warm start answer every query cold through search(). The warm
  /// tree streams of one index share about 35 bytes per base point at d = 48 (their own 24-axis
  /// projection: 8-bit codes and a slot per point, two copies of a box and a bound per block of 64
  /// points), built by the first open_stream (a principal-axis fit, a kd split of the projected base,
  /// which needs a temporary 4 bytes per point and axis, and one pass over it; thread-safe) and again
  /// after build(); each stream adds a mark byte per row and its keys (a quarter byte per point).
  std::unique_ptr<StreamSearch> open_stream(int k, const QueryParams* params = nullptr,
                                            const StreamOptions& options = {}) const;

  /// Validates query-time parameters (unknown names are an error listing the valid ones).
  /// Methods without query knobs accept only an empty map.
  virtual std::unique_ptr<QueryParams> make_query_params(const ParamMap& params) const;

  /// Bytes the index holds beyond the database itself (measured from its containers' capacities).
  virtual std::size_t memory_bytes() const = 0;

  /// Number of points built over, and their dimension.
  virtual std::int64_t size() const = 0;
  virtual std::int64_t dim() const = 0;

  /// Writes this built index to `path` (replaced atomically: written beside it, then renamed). The
  /// base is not written, only its shape and checksum. Throws SearchError before build(), for a
  /// method that cannot be saved (saved_base() is {}), or on an I/O error, naming the file.
  void save(const std::string& path) const;
  /// Reads an index saved by save() and attaches it to `base`, which must be the base it was built
  /// over (same shape and bytes: checked) and is borrowed exactly as build() borrows it. Query
  /// parameters are not saved (pass them to search as usual). Throws SearchError naming the file and
  /// the problem: missing, not an index file, another format version, truncated, corrupt, other base.
  static std::unique_ptr<Index> load(const std::string& path, MatrixView base);

  /// Methods that can be saved return the base they were built over ({} before build()); the
  /// default {} means "cannot be saved", and save() says so.
  virtual MatrixView saved_base() const;
  /// The method's state after build() (everything but the base), for save(); the inverse of
  /// load_state. Composites call these on their sub-indexes. Defaults throw SearchError.
  virtual void save_state(IndexWriter& out) const;
  /// Restores the state save_state wrote, over `base` (already checked against the file); throws
  /// SearchError (through `in`) on inconsistent state.
  virtual void load_state(IndexReader& in, MatrixView base);

 protected:
  /// The method's stream (called by open_stream after its checks). Default: cold, through search().
  virtual std::unique_ptr<StreamSearch> make_stream(int k, const QueryParams* params,
                                                    const StreamOptions& options) const;
};

}  // namespace posebench::search
