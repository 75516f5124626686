#include "core/gcs/prototype_store.h"

#include <algorithm>
#include <cassert>
#include <limits>

#include "core/gcs/bmu_search.h"

namespace topomap::gcs {

PrototypeStore::PrototypeStore(int dimension) : dimension_(dimension) {
  matrix_.resize(0, dimension_);
}

int PrototypeStore::Add(NodeId id, const float* prototype) {
  int slot;
  if (!free_.empty()) {
    slot = free_.back();
    free_.pop_back();
  } else {
    slot = slot_limit_++;
    if (slot >= matrix_.rows()) {
      // Doubling keeps Add amortised O(D); conservativeResize keeps the rows
      // of a row-major matrix in place.
      const Eigen::Index old_rows = matrix_.rows();
      const Eigen::Index rows = std::max<Eigen::Index>(64, 2 * old_rows);
      matrix_.conservativeResize(rows, dimension_);
      matrix_.bottomRows(rows - old_rows).setZero();
      squared_norms_.conservativeResize(rows);
      squared_norms_.tail(rows - old_rows)
          .setConstant(std::numeric_limits<float>::infinity());
      ids_.resize(rows, NodeId(-1));
    }
  }
  std::copy(prototype, prototype + dimension_, mutable_row(slot));
  ids_[slot] = id;
  RefreshNorm(slot);
  ++size_;
  return slot;
}

void PrototypeStore::Remove(int slot) {
  assert(live(slot));
  std::fill(mutable_row(slot), mutable_row(slot) + dimension_, 0.0f);
  squared_norms_[slot] = std::numeric_limits<float>::infinity();
  ids_[slot] = NodeId(-1);
  free_.push_back(slot);
  --size_;
}

void PrototypeStore::RefreshNorm(int slot) {
  squared_norms_[slot] = SquaredNorm(row(slot), dimension_);
}

}  // namespace topomap::gcs
