#include "tests/map_readback.h"

#include "absl/strings/str_cat.h"
#include "tests/test_scene.h"

namespace topomap::tests {

absl::StatusOr<StoredFrames> ReadStoredFrames(
    const std::shared_ptr<grpc::Channel>& channel, const std::string& map,
    const std::string& token) {
  StoredFrames out;
  auto maps = v1::MapService::NewStub(channel);
  v1::DescribeMapRequest d;
  d.set_map_id(map);
  v1::MapDescription desc;
  grpc::Status s = maps->DescribeMap(Ctx(token).get(), d, &desc);
  if (!s.ok()) {
    return absl::UnavailableError(
        absl::StrCat("DescribeMap: ", s.error_message()));
  }
  out.frames = desc.frames();
  auto inspect = v1::InspectionService::NewStub(channel);
  v1::GetMapGraphRequest g;
  g.set_map_id(map);
  g.set_include_trajectories(true);
  auto ctx = Ctx(token);
  auto reader = inspect->GetMapGraph(ctx.get(), g);
  v1::MapGraphPage page;
  bool last = false;
  while (reader->Read(&page)) {
    for (const v1::VehicleTrack& t : page.vehicles()) {
      std::vector<int64_t>& seqs = out.sequences[t.vehicle().vehicle_id()];
      for (const v1::TrajectoryPoint& p : t.trajectory()) {
        seqs.push_back(p.sequence());
      }
    }
    last = page.last();
  }
  s = reader->Finish();
  if (!s.ok()) {
    return absl::UnavailableError(
        absl::StrCat("GetMapGraph: ", s.error_message()));
  }
  if (!last) return absl::DataLossError("GetMapGraph: no last page");
  return out;
}

}  // namespace topomap::tests
