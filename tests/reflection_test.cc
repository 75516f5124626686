// gRPC server reflection: off unless --reflection; with it, the services a
// tool like grpcurl would list, and topomap.v1's descriptors.
#include <google/protobuf/descriptor.pb.h>
#include <gtest/gtest.h>

#include <set>

#include "grpc/reflection/v1alpha/reflection.grpc.pb.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

namespace refl = ::grpc::reflection::v1alpha;

// Sends one reflection request on a fresh stream; the response, or the
// stream's status when there was none.
grpc::Status Ask(ServerProcess& server, const refl::ServerReflectionRequest& r,
                 refl::ServerReflectionResponse* out) {
  auto stub = refl::ServerReflection::NewStub(server.channel());
  auto ctx = Ctx();
  auto stream = stub->ServerReflectionInfo(ctx.get());
  stream->Write(r);
  stream->WritesDone();
  bool got = stream->Read(out);
  refl::ServerReflectionResponse extra;
  while (stream->Read(&extra)) {
  }
  grpc::Status s = stream->Finish();
  if (s.ok() && !got) {
    return grpc::Status(grpc::StatusCode::INTERNAL, "no response");
  }
  return s;
}

refl::ServerReflectionRequest ListServices() {
  refl::ServerReflectionRequest r;
  r.set_list_services("");
  return r;
}

TEST(ReflectionTest, OffByDefault) {
  auto s = ServerProcess::Start();
  ASSERT_TRUE(s.ok()) << s.status();
  refl::ServerReflectionResponse resp;
  EXPECT_EQ(Ask(**s, ListServices(), &resp).error_code(),
            grpc::StatusCode::UNIMPLEMENTED);
  // The server is otherwise fine.
  auto maps = v1::MapService::NewStub((*s)->channel());
  v1::ListMapsResponse list;
  EXPECT_TRUE(maps->ListMaps(Ctx().get(), {}, &list).ok());
  EXPECT_EQ((*s)->Stop(), 0);
}

TEST(ReflectionTest, ListsTheServicesAndDescribesTheApi) {
  auto s = ServerProcess::Start("", {"--reflection"});
  ASSERT_TRUE(s.ok()) << s.status();
  refl::ServerReflectionResponse resp;
  grpc::Status st = Ask(**s, ListServices(), &resp);
  ASSERT_TRUE(st.ok()) << st.error_message();
  ASSERT_TRUE(resp.has_list_services_response()) << resp.DebugString();
  std::set<std::string> names;
  for (const auto& svc : resp.list_services_response().service()) {
    names.insert(svc.name());
  }
  for (const char* want :
       {"topomap.v1.MapService", "topomap.v1.MappingService",
        "topomap.v1.NavigationService", "topomap.v1.InspectionService",
        "topomap.v1.BackupService", "grpc.health.v1.Health",
        "grpc.reflection.v1alpha.ServerReflection"}) {
    EXPECT_EQ(names.count(want), 1u) << want << " not listed";
  }

  // The file behind a service, parsed as a FileDescriptorProto: what a
  // client needs to call the API without the .proto.
  refl::ServerReflectionRequest by_symbol;
  by_symbol.set_file_containing_symbol("topomap.v1.MappingService");
  st = Ask(**s, by_symbol, &resp);
  ASSERT_TRUE(st.ok()) << st.error_message();
  ASSERT_TRUE(resp.has_file_descriptor_response()) << resp.DebugString();
  bool found = false;
  for (const std::string& bytes :
       resp.file_descriptor_response().file_descriptor_proto()) {
    google::protobuf::FileDescriptorProto file;
    ASSERT_TRUE(file.ParseFromString(bytes));
    if (file.package() != "topomap.v1") continue;
    for (const auto& svc : file.service()) {
      if (svc.name() != "MappingService") continue;
      found = true;
      std::set<std::string> methods;
      for (const auto& m : svc.method()) methods.insert(m.name());
      EXPECT_EQ(methods.count("IngestFrame"), 1u);
      EXPECT_EQ(methods.count("IngestStream"), 1u);
    }
  }
  EXPECT_TRUE(found) << "no topomap.v1.MappingService in the descriptors";

  // The health service is described too (grpcurl can call it).
  refl::ServerReflectionRequest health;
  health.set_file_containing_symbol("grpc.health.v1.Health");
  st = Ask(**s, health, &resp);
  ASSERT_TRUE(st.ok()) << st.error_message();
  ASSERT_TRUE(resp.has_file_descriptor_response()) << resp.DebugString();
  google::protobuf::FileDescriptorProto health_file;
  ASSERT_TRUE(health_file.ParseFromString(
      resp.file_descriptor_response().file_descriptor_proto(0)));
  EXPECT_EQ(health_file.package(), "grpc.health.v1");

  // An unknown symbol is an error response on a stream that stays OK.
  refl::ServerReflectionRequest unknown;
  unknown.set_file_containing_symbol("topomap.v1.NoSuchService");
  st = Ask(**s, unknown, &resp);
  ASSERT_TRUE(st.ok()) << st.error_message();
  ASSERT_TRUE(resp.has_error_response());
  EXPECT_EQ(resp.error_response().error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ((*s)->Stop(), 0) << (*s)->Log();
}

}  // namespace
}  // namespace topomap::tests
