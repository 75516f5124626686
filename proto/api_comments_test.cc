// Every message, enum, enum value, field, oneof, service and rpc of
// topomap.proto has a leading comment of its own (Google's API guidelines;
// api-linter's core::0192::has-comments). protoc parses the .proto source
// at build time into a descriptor set with its SourceCodeInfo
// (--include_source_info); this test reads that set and walks every
// element.

#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "google/protobuf/descriptor.pb.h"
#include "gtest/gtest.h"

namespace topomap::proto {
namespace {

using google::protobuf::DescriptorProto;
using google::protobuf::EnumDescriptorProto;
using google::protobuf::FileDescriptorProto;
using google::protobuf::FileDescriptorSet;

// Field numbers of descriptor.proto, the steps of a SourceCodeInfo path.
constexpr int kFileMessageType = 4;
constexpr int kFileEnumType = 5;
constexpr int kFileService = 6;
constexpr int kMessageField = 2;
constexpr int kMessageNestedType = 3;
constexpr int kMessageEnumType = 4;
constexpr int kMessageOneofDecl = 8;
constexpr int kEnumValue = 2;
constexpr int kServiceMethod = 2;

// The full names of the elements of `file` that have no leading comment
// (a comment on the line before, not a trailing one).
class MissingComments {
 public:
  explicit MissingComments(const FileDescriptorProto& file) {
    for (const auto& loc : file.source_code_info().location()) {
      std::vector<int> path(loc.path().begin(), loc.path().end());
      if (!absl::StripAsciiWhitespace(loc.leading_comments()).empty()) {
        commented_[path] = true;
      }
    }
    const std::string prefix = file.package().empty()
                                   ? std::string()
                                   : absl::StrCat(file.package(), ".");
    for (int i = 0; i < file.message_type_size(); ++i) {
      Message(file.message_type(i), prefix, {kFileMessageType, i});
    }
    for (int i = 0; i < file.enum_type_size(); ++i) {
      Enum(file.enum_type(i), prefix, {kFileEnumType, i});
    }
    for (int i = 0; i < file.service_size(); ++i) {
      const auto& s = file.service(i);
      const std::vector<int> path = {kFileService, i};
      const std::string name = prefix + s.name();
      Check(path, name);
      for (int j = 0; j < s.method_size(); ++j) {
        Check(Append(path, kServiceMethod, j),
              absl::StrCat(name, ".", s.method(j).name()));
      }
    }
  }

  const std::vector<std::string>& names() const { return missing_; }

 private:
  static std::vector<int> Append(std::vector<int> path, int a, int b) {
    path.push_back(a);
    path.push_back(b);
    return path;
  }

  void Check(const std::vector<int>& path, const std::string& name) {
    if (!commented_.count(path)) missing_.push_back(name);
  }

  void Message(const DescriptorProto& m, const std::string& prefix,
               const std::vector<int>& path) {
    const std::string name = prefix + m.name();
    Check(path, name);
    for (int i = 0; i < m.field_size(); ++i) {
      Check(Append(path, kMessageField, i),
            absl::StrCat(name, ".", m.field(i).name()));
    }
    for (int i = 0; i < m.oneof_decl_size(); ++i) {
      const std::string& oneof = m.oneof_decl(i).name();
      // proto3 `optional` makes a synthetic oneof "_<field>" the source does
      // not spell; its field's comment is the one that counts.
      bool synthetic = false;
      for (const auto& f : m.field()) {
        synthetic |=
            f.proto3_optional() && f.has_oneof_index() && f.oneof_index() == i;
      }
      if (!synthetic) {
        Check(Append(path, kMessageOneofDecl, i),
              absl::StrCat(name, ".", oneof));
      }
    }
    for (int i = 0; i < m.nested_type_size(); ++i) {
      // Map entries are generated, not written.
      if (m.nested_type(i).options().map_entry()) continue;
      Message(m.nested_type(i), name + ".",
              Append(path, kMessageNestedType, i));
    }
    for (int i = 0; i < m.enum_type_size(); ++i) {
      Enum(m.enum_type(i), name + ".", Append(path, kMessageEnumType, i));
    }
  }

  void Enum(const EnumDescriptorProto& e, const std::string& prefix,
            const std::vector<int>& path) {
    const std::string name = prefix + e.name();
    Check(path, name);
    for (int i = 0; i < e.value_size(); ++i) {
      Check(Append(path, kEnumValue, i),
            absl::StrCat(name, ".", e.value(i).name()));
    }
  }

  std::map<std::vector<int>, bool> commented_;
  std::vector<std::string> missing_;
};

FileDescriptorSet ReadSet() {
  std::ifstream in(TOPOMAP_PROTO_DESCRIPTOR_SET, std::ios::binary);
  std::stringstream bytes;
  bytes << in.rdbuf();
  FileDescriptorSet set;
  EXPECT_TRUE(in.good() || in.eof()) << TOPOMAP_PROTO_DESCRIPTOR_SET;
  EXPECT_TRUE(set.ParseFromString(bytes.str())) << TOPOMAP_PROTO_DESCRIPTOR_SET;
  return set;
}

TEST(ApiCommentsTest, EveryElementOfTopomapProtoHasALeadingComment) {
  const FileDescriptorSet set = ReadSet();
  ASSERT_EQ(set.file_size(), 1);
  const FileDescriptorProto& file = set.file(0);
  ASSERT_EQ(file.name(), "topomap/v1/topomap.proto");
  // Without source info every element would look uncommented; make sure
  // the set carries it (and so that the walk below sees real locations).
  ASSERT_GT(file.source_code_info().location_size(), 100);
  ASSERT_GT(file.message_type_size(), 40);
  const MissingComments missing(file);
  EXPECT_TRUE(missing.names().empty())
      << "no leading comment on: " << absl::StrJoin(missing.names(), ", ");
}

// The checker itself finds what has no comment: a file with a commented
// message holding one commented and one uncommented field, a nested enum
// without a comment and a commented service with an uncommented rpc.
TEST(ApiCommentsTest, TheCheckerNamesEveryUncommentedElement) {
  FileDescriptorProto file;
  file.set_package("p");
  DescriptorProto* m = file.add_message_type();
  m->set_name("M");
  m->add_field()->set_name("commented");
  m->add_field()->set_name("bare");
  EnumDescriptorProto* e = m->add_enum_type();
  e->set_name("E");
  e->add_value()->set_name("E_ZERO");
  auto* s = file.add_service();
  s->set_name("S");
  s->add_method()->set_name("Call");
  auto comment = [&](std::vector<int> path, const char* text) {
    auto* loc = file.mutable_source_code_info()->add_location();
    for (int p : path) loc->add_path(p);
    loc->set_leading_comments(text);
  };
  comment({kFileMessageType, 0}, " A message.\n");
  comment({kFileMessageType, 0, kMessageField, 0}, " A field.\n");
  // Only whitespace is no comment.
  comment({kFileMessageType, 0, kMessageField, 1}, " \n");
  comment({kFileService, 0}, " A service.\n");
  const MissingComments missing(file);
  EXPECT_EQ(missing.names(),
            (std::vector<std::string>{"p.M.bare", "p.M.E", "p.M.E.E_ZERO",
                                      "p.S.Call"}));
}

}  // namespace
}  // namespace topomap::proto
