// Exact k-NN as a plain function: the search core's `brute` without the registry, for code that only
// needs ground truth (the database builder takes it as datasets_tools' ExactKnn).
// Shapes, units and padding as Index::search (search/index.h): base n × d, queries m × d, row-major
// float32; ids and dists m × k, true Euclidean distances ascending, padded -1 / +inf when n < k.
// Distances are bit-identical to every exact method's (brute.cpp says why).
// Threads: reentrant; the batch itself runs on OpenMP's default thread count.
#pragma once

#include <cstdint>

#include "search/index.h"

namespace posebench::search {

/// Throws SearchError on an empty base, NaN/inf values, mismatched dimensions or k <= 0.
void exact_knn(MatrixView base, MatrixView queries, int k, std::int64_t* ids, float* dists);

}  // namespace posebench::search
