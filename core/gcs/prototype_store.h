#ifndef TOPOMAP_CORE_GCS_PROTOTYPE_STORE_H_
#define TOPOMAP_CORE_GCS_PROTOTYPE_STORE_H_

#include <Eigen/Core>
#include <vector>

#include "core/common/descriptors.h"
#include "core/common/ids.h"

namespace topomap::gcs {

// The prototypes of a network as one dense N x D row-major float matrix of
// "slots", so that the best-matching-unit search over all cells is a single
// blocked matrix product (see bmu_search.h). Each slot caches its squared
// norm; a free slot holds zeros and a +inf norm, so it can never win a
// search. Freed slots are reused last-in first-out, which keeps slot
// assignment a deterministic function of the sequence of Add/Remove calls.
//
// Thread-compatible: const methods may run concurrently; anything else needs
// exclusive access.
class PrototypeStore {
 public:
  explicit PrototypeStore(int dimension);

  int dimension() const { return dimension_; }
  int size() const { return size_; }  // live slots
  // Every live slot is below this; searches scan [0, slot_limit()).
  int slot_limit() const { return slot_limit_; }

  // Stores `prototype` (dimension() floats) for `id`; returns its slot.
  int Add(NodeId id, const float* prototype);
  // Frees a live slot.
  void Remove(int slot);

  bool live(int slot) const { return ids_[slot].value() >= 0; }
  NodeId id(int slot) const { return ids_[slot]; }
  const float* row(int slot) const { return matrix_.data() + Offset(slot); }
  // Callers that write through this must call RefreshNorm(slot) before the
  // store is searched again (GrowingCellStructures does it once per frame).
  float* mutable_row(int slot) { return matrix_.data() + Offset(slot); }
  void RefreshNorm(int slot);

  // All slots (capacity rows; rows >= slot_limit() are free).
  const DescriptorMatrix& matrix() const { return matrix_; }
  const Eigen::VectorXf& squared_norms() const { return squared_norms_; }

 private:
  Eigen::Index Offset(int slot) const {
    return static_cast<Eigen::Index>(slot) * dimension_;
  }

  int dimension_;
  int size_ = 0;
  int slot_limit_ = 0;
  DescriptorMatrix matrix_;
  Eigen::VectorXf squared_norms_;
  std::vector<NodeId> ids_;  // NodeId(-1) for a free slot
  std::vector<int> free_;    // freed slots below slot_limit_, LIFO
};

}  // namespace topomap::gcs

#endif  // TOPOMAP_CORE_GCS_PROTOTYPE_STORE_H_
