#include "client/file_storage_parser.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "absl/strings/str_cat.h"

namespace topomap::client {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using Type = FileStorageNode::Type;

FileStorageNode ParseOk(const std::string& text) {
  absl::StatusOr<FileStorageNode> n = FileStorageParser::Parse(text);
  EXPECT_TRUE(n.ok()) << n.status() << "\n" << text;
  return n.ok() ? *std::move(n) : FileStorageNode{};
}

std::string ParseError(const std::string& text,
                       const FileStorageLimits& limits = {}) {
  absl::StatusOr<FileStorageNode> n = FileStorageParser::Parse(text, limits);
  EXPECT_FALSE(n.ok()) << text;
  if (n.ok()) return "";
  EXPECT_EQ(n.status().code(), absl::StatusCode::kInvalidArgument);
  return std::string(n.status().message());
}

TEST(FileStorageParserTest, YamlBlockAndFlowStyles) {
  const FileStorageNode root = ParseOk(
      "%YAML:1.0\n"
      "---\n"
      "a: 12   # a comment\n"
      "b: -1.5e-3\n"
      "c: hello world\n"
      "d: \"quoted: \\\"x\\\" \\u00e9\"\n"
      "e: 'it''s'\n"
      "f: [ 1, 2.,\n"
      "     3 ]\n"
      "g: { x: 1, \"y\": [ a, b ] }\n"
      "h:\n"
      "   -\n"
      "      k: 1\n"
      "   - k: 2\n"
      "     m: !!opencv-matrix\n"
      "        rows: 1\n"
      "   - - 5\n"
      "i:\n"
      "- 7\n"
      "j: .Nan\n"
      "k: -.Inf\n"
      "l: 99999999999999999999\n"
      "m: 1.2.3\n");
  ASSERT_EQ(root.type, Type::kMap);
  ASSERT_EQ(root.members.size(), 13u);
  const FileStorageNode* a = root.Find("a");
  ASSERT_NE(a, nullptr);
  EXPECT_EQ(a->type, Type::kInt);
  EXPECT_EQ(a->integer, 12);
  EXPECT_EQ(a->line, 3);
  EXPECT_EQ(root.Find("b")->type, Type::kReal);
  EXPECT_DOUBLE_EQ(root.Find("b")->real, -1.5e-3);
  EXPECT_EQ(root.Find("c")->string, "hello world");
  EXPECT_EQ(root.Find("d")->string, "quoted: \"x\" \xc3\xa9");
  EXPECT_EQ(root.Find("e")->string, "it's");
  EXPECT_THAT(root.Find("f")->numbers, ElementsAre(1, 2, 3));
  EXPECT_TRUE(root.Find("f")->items.empty());
  const FileStorageNode* g = root.Find("g");
  EXPECT_EQ(g->Find("x")->integer, 1);
  ASSERT_EQ(g->Find("y")->items.size(), 2u);
  EXPECT_EQ(g->Find("y")->items[1].string, "b");
  const FileStorageNode* h = root.Find("h");
  ASSERT_EQ(h->type, Type::kSeq);
  ASSERT_EQ(h->items.size(), 3u);
  EXPECT_EQ(h->items[0].Find("k")->integer, 1);
  EXPECT_EQ(h->items[1].Find("k")->integer, 2);
  EXPECT_EQ(h->items[1].Find("m")->tag, "opencv-matrix");
  EXPECT_EQ(h->items[1].Find("m")->Find("rows")->integer, 1);
  EXPECT_THAT(h->items[2].numbers, ElementsAre(5));
  EXPECT_THAT(root.Find("i")->numbers, ElementsAre(7));
  EXPECT_TRUE(std::isnan(root.Find("j")->real));
  EXPECT_EQ(root.Find("k")->real, -INFINITY);
  EXPECT_EQ(root.Find("l")->type, Type::kReal);
  EXPECT_EQ(root.Find("m")->type, Type::kString);
}

TEST(FileStorageParserTest, JsonTypeIdIsTheTag) {
  const FileStorageNode root = ParseOk(
      "{\n  \"m\": { \"type_id\": \"opencv-matrix\", \"rows\": 2,\n"
      "    \"data\": [ 1.5, .Nan ] },\n  \"s\": \"a\\/b\" }\n");
  const FileStorageNode* m = root.Find("m");
  ASSERT_NE(m, nullptr);
  EXPECT_EQ(m->tag, "opencv-matrix");
  EXPECT_EQ(m->Find("type_id"), nullptr);
  EXPECT_EQ(m->Find("rows")->integer, 2);
  EXPECT_EQ(m->Find("rows")->line, 2);
  EXPECT_EQ(m->Find("data")->size(), 2);
  EXPECT_EQ(root.Find("s")->string, "a/b");
}

TEST(FileStorageParserTest, XmlMapsSequencesAndText) {
  const FileStorageNode root = ParseOk(
      "<?xml version=\"1.0\"?>\n<!-- written by hand -->\n<opencv_storage>\n"
      "<n>3</n>\n<name>\"a b\"</name>\n<list>1 2.5 x</list>\n"
      "<seq><_>1</_><_><k>v</k></_></seq>\n"
      "<m type_id='opencv-matrix'><rows>1</rows></m>\n<e/>\n"
      "</opencv_storage>\n");
  ASSERT_EQ(root.type, Type::kMap);
  EXPECT_EQ(root.Find("n")->type, Type::kInt);
  EXPECT_EQ(root.Find("n")->integer, 3);
  EXPECT_EQ(root.Find("name")->string, "a b");
  const FileStorageNode* list = root.Find("list");
  ASSERT_EQ(list->type, Type::kSeq);
  ASSERT_EQ(list->items.size(), 3u);  // not all numbers
  EXPECT_EQ(list->items[2].string, "x");
  const FileStorageNode* seq = root.Find("seq");
  ASSERT_EQ(seq->type, Type::kSeq);
  ASSERT_EQ(seq->items.size(), 2u);
  EXPECT_EQ(seq->items[1].Find("k")->string, "v");
  EXPECT_EQ(root.Find("m")->tag, "opencv-matrix");
  EXPECT_EQ(root.Find("m")->line, 8);
  EXPECT_EQ(root.Find("e")->type, Type::kNone);
}

TEST(FileStorageParserTest, ErrorsNameTheLineAndTheRule) {
  EXPECT_THAT(ParseError("a: 1\nb: [ 1, 2\n\n"),
              HasSubstr("line 2: `[` is not closed"));
  EXPECT_THAT(ParseError("a: { x: 1 y: 2 }\n"),
              HasSubstr("line 1: a `key: value` where a single value "
                        "belongs"));
  EXPECT_THAT(ParseError("{ \"a\" 1 }"),
              HasSubstr("line 1: a `:` must follow the key 'a', not `1`"));
  EXPECT_THAT(ParseError("a: [ 1 2 ] x\n"),
              HasSubstr("line 1: unexpected `x` after the value"));
  EXPECT_THAT(ParseError("a: 1\n  b: 2\n"),
              HasSubstr("line 2: bad indentation (column 2; the map's keys "
                        "are at column 0)"));
  EXPECT_THAT(ParseError("a:\n  b: 1\n c: 2\n"),
              HasSubstr("line 3: bad indentation (column 1; the map's keys "
                        "are at column 0)"));
  EXPECT_THAT(ParseError("a: \"open\n"),
              HasSubstr("line 1: the quoted string is not closed"));
  EXPECT_THAT(ParseError("a: \"\\q\"\n"), HasSubstr("line 1: unknown escape"));
  EXPECT_THAT(ParseError("{ \"a\": 1, }x"),
              HasSubstr("line 1: content after the top-level object"));
  EXPECT_THAT(ParseError("<opencv_storage><a>1</b></opencv_storage>"),
              HasSubstr("line 1: </b> closes <a> of line 1"));
  EXPECT_THAT(ParseError("<opencv_storage><a>1<b/></a></opencv_storage>"),
              HasSubstr("line 1: <a> holds both text and elements"));
  EXPECT_THAT(ParseError("<opencv_storage><a><_/><b/></a></opencv_storage>"),
              HasSubstr("holds both <_> (sequence) and named (map) elements"));
  EXPECT_THAT(ParseError("<opencv_storage>&nbsp;</opencv_storage>"),
              HasSubstr("line 1: unknown entity `&nbsp;`"));
  // Each tag alone on its line would recurse once more: refused at once.
  std::string tags;
  for (int i = 0; i < 100000; ++i) tags += "!t\n";
  EXPECT_THAT(ParseError(tags + "x: 1\n"),
              HasSubstr("line 2: a second tag for one value"));
  EXPECT_THAT(ParseError("<opencv_storage>\n<a>\n"),
              HasSubstr("line 2: the element <a> is not closed"));
}

TEST(FileStorageParserTest, LimitsAreExactBounds) {
  FileStorageLimits limits;
  limits.max_depth = 3;
  // The top map, a sequence, a sequence: 3 levels.
  EXPECT_TRUE(FileStorageParser::Parse("a: [ [ 1 ] ]\n", limits).ok());
  EXPECT_THAT(ParseError("a: [ [ [ 1 ] ] ]\n", limits),
              HasSubstr("line 1: nested deeper than 3 levels"));
  EXPECT_THAT(ParseError("a:\n - - - 1\n", limits),
              HasSubstr("line 2: nested deeper than 3 levels"));

  limits = {};
  limits.max_line_bytes = 8;
  EXPECT_TRUE(FileStorageParser::Parse("a: 12345\nb: 1", limits).ok());
  EXPECT_THAT(ParseError("a: 12345\nb: 123456\n", limits),
              HasSubstr("line 2: the line is longer than 8 bytes"));

  limits = {};
  limits.max_bytes = 10;
  EXPECT_THAT(ParseError("a: 123456789\n", limits),
              HasSubstr("the text is longer than 10 bytes"));

  limits = {};
  limits.max_nodes = 3;  // members and non-number items
  EXPECT_TRUE(
      FileStorageParser::Parse("a: [ 1, 2, 3, 4, 5 ]\nb: x\n", limits).ok());
  EXPECT_THAT(ParseError("a: [ x, y, z ]\n", limits),
              HasSubstr("line 1: more than 3 values"));
  // Numbers kept as numbers until a non-number comes; then they count.
  EXPECT_THAT(ParseError("a: [ 1, 2, 3, x ]\n", limits),
              HasSubstr("line 1: more than 3 values"));

  limits = {};
  limits.max_depth = 0;
  EXPECT_FALSE(FileStorageParser::Parse("a: 1", limits).ok());
}

// Text that is only blanks, comments or directives is an empty document.
TEST(FileStorageParserTest, EmptyDocuments) {
  for (const char* text : {"", "\n\n", "# nothing\n", "%YAML:1.0\n---\n"}) {
    absl::StatusOr<FileStorageNode> n = FileStorageParser::Parse(text);
    ASSERT_TRUE(n.ok()) << text;
    EXPECT_EQ(n->type, Type::kNone) << text;
  }
}

}  // namespace
}  // namespace topomap::client
