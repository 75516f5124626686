#include "client/file_storage_parser.h"

#include <charconv>
#include <cmath>
#include <limits>
#include <unordered_set>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"

namespace topomap::client {
namespace {

using Node = FileStorageNode;
using Type = FileStorageNode::Type;

bool IsBlank(char c) { return c == ' ' || c == '\t' || c == '\r'; }

// `text` as an integer, a real or a string (a plain, unquoted scalar).
Node Classify(std::string text, int64_t line) {
  Node n;
  n.line = line;
  absl::string_view s = text;
  absl::string_view unsigned_part = s;
  bool negative = false;
  if (!s.empty() && (s[0] == '+' || s[0] == '-')) {
    negative = s[0] == '-';
    unsigned_part = s.substr(1);
  }
  // OpenCV writes these for NaN and the infinities.
  const std::string lower = absl::AsciiStrToLower(unsigned_part);
  if (lower == ".nan" && s.size() == 4) {
    n.type = Type::kReal;
    n.real = std::numeric_limits<double>::quiet_NaN();
    return n;
  }
  if (lower == ".inf") {
    n.type = Type::kReal;
    n.real = negative ? -std::numeric_limits<double>::infinity()
                      : std::numeric_limits<double>::infinity();
    return n;
  }
  const bool starts_numeric =
      !unsigned_part.empty() &&
      (absl::ascii_isdigit(unsigned_part[0]) ||
       (unsigned_part[0] == '.' && unsigned_part.size() > 1 &&
        absl::ascii_isdigit(unsigned_part[1])));
  if (starts_numeric) {
    // from_chars takes no '+'.
    const absl::string_view digits = s[0] == '+' ? unsigned_part : s;
    const char* end = digits.data() + digits.size();
    int64_t i = 0;
    auto [ip, iec] = std::from_chars(digits.data(), end, i);
    if (iec == std::errc() && ip == end) {
      n.type = Type::kInt;
      n.integer = i;
      n.real = static_cast<double>(i);
      return n;
    }
    double d = 0;
    auto [dp, dec] = std::from_chars(digits.data(), end, d);
    if ((dec == std::errc() || dec == std::errc::result_out_of_range) &&
        dp == end) {
      n.type = Type::kReal;
      n.real = dec == std::errc() ? d
               : negative         ? -std::numeric_limits<double>::infinity()
                                  : std::numeric_limits<double>::infinity();
      return n;
    }
  }
  n.type = Type::kString;
  n.string = std::move(text);
  return n;
}

class Parser {
 public:
  Parser(absl::string_view text, const FileStorageLimits& limits)
      : t_(text), limits_(limits) {}

  absl::StatusOr<Node> Run() {
    if (absl::Status s = CheckLines(); !s.ok()) return s;
    SkipToContent();
    if (AtEnd()) return Node{};
    if (Peek() == '<') return ParseXml();
    if (Peek() == '{') {
      json_ = true;
      absl::StatusOr<Node> root = ParseFlow();
      if (!root.ok()) return root;
      SkipToContent();
      if (!AtEnd()) return Error(line_, "content after the top-level object");
      return root;
    }
    return ParseYaml();
  }

 private:
  // ---- the cursor ----
  char Peek(size_t k = 0) const {
    return pos_ + k < t_.size() ? t_[pos_ + k] : '\0';
  }
  bool AtEnd() const { return pos_ >= t_.size(); }
  void Advance() {
    if (t_[pos_] == '\n') {
      ++line_;
      line_start_ = pos_ + 1;
    }
    ++pos_;
  }
  int64_t Column() const { return static_cast<int64_t>(pos_ - line_start_); }
  bool StartsWith(absl::string_view s) const {
    return t_.substr(pos_, s.size()) == s;
  }
  absl::Status Error(int64_t line, absl::string_view rule) const {
    return absl::InvalidArgumentError(absl::StrCat("line ", line, ": ", rule));
  }
  std::string Shown(char c) const {
    if (c == '\0') return "the end of the file";
    if (c == '\n') return "the end of the line";
    return absl::StrCat("`", std::string(1, c), "`");
  }

  // NUL bytes (no text format holds one) and overlong lines, before any
  // parsing.
  absl::Status CheckLines() const {
    if (static_cast<int64_t>(t_.size()) > limits_.max_bytes) {
      return Error(1, absl::StrCat("the text is longer than ",
                                   limits_.max_bytes, " bytes"));
    }
    int64_t line = 1;
    size_t start = 0;
    for (size_t i = 0; i < t_.size(); ++i) {
      const unsigned char c = static_cast<unsigned char>(t_[i]);
      if (c == 0) {
        return Error(line, absl::StrCat("a NUL byte at offset ", i));
      }
      if ((c < 0x20 && c != '\t' && c != '\n' && c != '\r') || c == 0x7F) {
        return Error(line, absl::StrCat("a control character (byte ",
                                        static_cast<int>(c), ") at offset ", i,
                                        "; the file must be text"));
      }
      if (t_[i] == '\n' || i + 1 == t_.size()) {
        const size_t length = i - start + (t_[i] == '\n' ? 0 : 1);
        if (static_cast<int64_t>(length) > limits_.max_line_bytes) {
          return Error(line, absl::StrCat("the line is longer than ",
                                          limits_.max_line_bytes, " bytes"));
        }
        ++line;
        start = i + 1;
      }
    }
    return absl::OkStatus();
  }

  absl::Status Enter(int64_t line) {
    if (++depth_ > limits_.max_depth) {
      return Error(line, absl::StrCat("nested deeper than ", limits_.max_depth,
                                      " levels"));
    }
    return absl::OkStatus();
  }
  absl::Status CountNode(int64_t line) {
    if (++nodes_ > limits_.max_nodes) {
      return Error(line, absl::StrCat("more than ", limits_.max_nodes,
                                      " values (numbers of a matrix's data "
                                      "excepted)"));
    }
    return absl::OkStatus();
  }
  absl::Status AddItem(Node* seq, Node item) {
    if (item.IsNumber() && seq->items.empty()) {
      seq->numbers.push_back(item.real);
      return absl::OkStatus();
    }
    if (!seq->numbers.empty()) {
      for (double v : seq->numbers) {
        if (absl::Status s = CountNode(item.line); !s.ok()) return s;
        Node n;
        n.type = Type::kReal;
        n.real = v;
        n.line = seq->line;
        seq->items.push_back(std::move(n));
      }
      seq->numbers.clear();
      seq->numbers.shrink_to_fit();
    }
    if (absl::Status s = CountNode(item.line); !s.ok()) return s;
    seq->items.push_back(std::move(item));
    return absl::OkStatus();
  }
  absl::Status AddMember(Node* map, std::unordered_set<std::string>* keys,
                         std::string key, Node value, int64_t line) {
    if (!keys->insert(key).second) {
      return Error(line, absl::StrCat("the key '", key, "' appears twice"));
    }
    if (absl::Status s = CountNode(line); !s.ok()) return s;
    map->members.push_back({std::move(key), std::move(value)});
    return absl::OkStatus();
  }

  // Blanks, `#` comments and line ends, to the next content or the end.
  void SkipToContent() {
    for (;;) {
      const char c = Peek();
      if (IsBlank(c) || c == '\n') {
        Advance();
      } else if (c == '#' && !json_) {
        while (!AtEnd() && Peek() != '\n') Advance();
      } else {
        return;
      }
    }
  }
  void SkipBlanksInLine() {
    while (IsBlank(Peek())) Advance();
  }
  // After an inline value: only blanks or a comment may follow on its line.
  absl::Status ExpectLineEnd() {
    SkipBlanksInLine();
    if (Peek() == '#') {
      while (!AtEnd() && Peek() != '\n') Advance();
    }
    if (!AtEnd() && Peek() != '\n') {
      return Error(line_, absl::StrCat("unexpected ", Shown(Peek()),
                                       " after the value"));
    }
    SkipToContent();
    return absl::OkStatus();
  }
  // At a line's first content: its indentation is spaces only.
  absl::Status CheckIndentation() const {
    for (size_t i = line_start_; i < pos_; ++i) {
      if (t_[i] == '\t') {
        return Error(line_, "a tab in the indentation (indent with spaces)");
      }
    }
    return absl::OkStatus();
  }

  // ---- scalars ----
  // A "double" or 'single' quoted string on one line; pos_ at the quote.
  absl::StatusOr<Node> ParseQuoted() {
    const char quote = Peek();
    const int64_t line = line_;
    Advance();
    std::string out;
    for (;;) {
      if (AtEnd() || Peek() == '\n') {
        return Error(line, "the quoted string is not closed on its line");
      }
      const char c = Peek();
      if (c == quote) {
        if (quote == '\'' && Peek(1) == '\'') {
          out.push_back('\'');
          Advance();
          Advance();
          continue;
        }
        Advance();
        break;
      }
      if (c == '\\' && quote == '"') {
        Advance();
        const char e = Peek();
        switch (e) {
          case '"':
          case '\\':
          case '/':
          case '\'':
            out.push_back(e);
            break;
          case 'n':
            out.push_back('\n');
            break;
          case 't':
            out.push_back('\t');
            break;
          case 'r':
            out.push_back('\r');
            break;
          case 'b':
            out.push_back('\b');
            break;
          case 'f':
            out.push_back('\f');
            break;
          case 'u': {
            uint32_t code = 0;
            for (int i = 1; i <= 4; ++i) {
              const char h = Peek(i);
              if (!absl::ascii_isxdigit(h)) {
                return Error(line, "`\\u` needs 4 hexadecimal digits");
              }
              code = code * 16 + (absl::ascii_isdigit(h)
                                      ? h - '0'
                                      : absl::ascii_tolower(h) - 'a' + 10);
            }
            for (int i = 0; i < 4; ++i) Advance();
            if (code == 0) return Error(line, "`\\u0000` (a NUL character)");
            if (code < 0x80) {
              out.push_back(static_cast<char>(code));
            } else if (code < 0x800) {
              out.push_back(static_cast<char>(0xC0 | (code >> 6)));
              out.push_back(static_cast<char>(0x80 | (code & 0x3F)));
            } else {
              out.push_back(static_cast<char>(0xE0 | (code >> 12)));
              out.push_back(static_cast<char>(0x80 | ((code >> 6) & 0x3F)));
              out.push_back(static_cast<char>(0x80 | (code & 0x3F)));
            }
            break;
          }
          default:
            return Error(line, absl::StrCat("unknown escape `\\",
                                            std::string(1, e == '\n' ? ' ' : e),
                                            "` in a quoted string"));
        }
        Advance();
        continue;
      }
      out.push_back(c);
      Advance();
    }
    Node n;
    n.type = Type::kString;
    n.line = line;
    n.string = std::move(out);
    return n;
  }

  // A plain scalar to the end of the line, a ` #` comment or (in flow
  // context) a `,`, `]` or `}`.
  absl::StatusOr<Node> ParsePlain(bool flow) {
    const int64_t line = line_;
    const size_t start = pos_;
    while (!AtEnd()) {
      const char c = Peek();
      if (c == '\n') break;
      if (flow && (c == ',' || c == ']' || c == '}')) break;
      if (c == '#' && !json_ && pos_ > start && IsBlank(t_[pos_ - 1])) break;
      Advance();
    }
    absl::string_view text =
        absl::StripTrailingAsciiWhitespace(t_.substr(start, pos_ - start));
    if (text.empty()) {
      return Error(line,
                   absl::StrCat("a value is missing before ", Shown(Peek())));
    }
    if (text.find(": ") != absl::string_view::npos ||
        (!flow && text.back() == ':')) {
      return Error(line,
                   "a `key: value` where a single value belongs (a `,` "
                   "missing? quote the value, or put the map on lines of its "
                   "own)");
    }
    return Classify(std::string(text), line);
  }

  absl::StatusOr<Node> ParseScalar(bool flow) {
    if (Peek() == '"' || Peek() == '\'') return ParseQuoted();
    return ParsePlain(flow);
  }

  // `!tag` or `!!tag`, then blanks; "" when there is none.
  std::string ParseTag() {
    if (Peek() != '!') return "";
    while (Peek() == '!') Advance();
    const size_t start = pos_;
    while (!AtEnd() && !IsBlank(Peek()) && Peek() != '\n') Advance();
    std::string tag(t_.substr(start, pos_ - start));
    SkipBlanksInLine();
    return tag;
  }

  // ---- flow collections (YAML flow style, JSON) ----
  absl::StatusOr<Node> ParseFlowValue() {
    SkipToContent();
    if (AtEnd()) return Error(line_, "the file ends where a value belongs");
    const std::string tag = ParseTag();
    SkipToContent();
    absl::StatusOr<Node> n;
    const char c = Peek();
    if (c == '[' || c == '{') {
      n = ParseFlow();
    } else if (c == ']' || c == '}' || c == ',' || c == ':' || c == '\0') {
      return Error(line_, absl::StrCat("a value is missing before ", Shown(c)));
    } else {
      n = ParseScalar(/*flow=*/true);
    }
    if (n.ok() && !tag.empty()) n->tag = tag;
    return n;
  }

  // A key of a flow map: quoted, or plain up to the `:`.
  absl::StatusOr<std::string> ParseFlowKey() {
    if (Peek() == '"' || Peek() == '\'') {
      absl::StatusOr<Node> key = ParseQuoted();
      if (!key.ok()) return key.status();
      return std::move(key->string);
    }
    const size_t start = pos_;
    while (!AtEnd()) {
      const char c = Peek();
      if (c == ':' || c == ',' || c == '{' || c == '}' || c == '[' ||
          c == ']' || c == '\n' || c == '"') {
        break;
      }
      Advance();
    }
    absl::string_view key =
        absl::StripTrailingAsciiWhitespace(t_.substr(start, pos_ - start));
    if (key.empty()) {
      return Error(line_,
                   absl::StrCat("a key is missing before ", Shown(Peek())));
    }
    return std::string(key);
  }

  // pos_ at `[` or `{`.
  absl::StatusOr<Node> ParseFlow() {
    const char open = Peek();
    const char close = open == '[' ? ']' : '}';
    const int64_t open_line = line_;
    if (absl::Status s = Enter(open_line); !s.ok()) return s;
    Advance();
    Node node;
    node.line = open_line;
    node.type = open == '[' ? Type::kSeq : Type::kMap;
    std::unordered_set<std::string> keys;
    const std::string not_closed =
        absl::StrCat("`", std::string(1, open), "` is not closed (a `",
                     std::string(1, close), "` or a `,` is missing)");
    for (;;) {
      SkipToContent();
      if (AtEnd()) return Error(open_line, not_closed);
      if (Peek() == close) {
        Advance();
        break;
      }
      if (open == '[') {
        absl::StatusOr<Node> item = ParseFlowValue();
        if (!item.ok()) return item.status();
        if (absl::Status s = AddItem(&node, *std::move(item)); !s.ok()) {
          return s;
        }
      } else {
        const int64_t key_line = line_;
        absl::StatusOr<std::string> key = ParseFlowKey();
        if (!key.ok()) return key.status();
        SkipToContent();
        if (Peek() != ':') {
          return Error(line_, absl::StrCat("a `:` must follow the key '", *key,
                                           "', not ", Shown(Peek())));
        }
        Advance();
        absl::StatusOr<Node> value = ParseFlowValue();
        if (!value.ok()) return value.status();
        if (json_ && *key == "type_id" && value->type == Type::kString) {
          node.tag = value->string;
        } else if (absl::Status s = AddMember(&node, &keys, *std::move(key),
                                              *std::move(value), key_line);
                   !s.ok()) {
          return s;
        }
      }
      SkipToContent();
      if (AtEnd()) return Error(open_line, not_closed);
      if (Peek() == ',') {
        Advance();
      } else if (Peek() == close) {
        Advance();
        break;
      } else {
        return Error(line_, absl::StrCat("a `,` or `", std::string(1, close),
                                         "` must follow an element, not ",
                                         Shown(Peek())));
      }
    }
    --depth_;
    return node;
  }

  // ---- YAML block style ----
  absl::StatusOr<Node> ParseYaml() {
    // Directives (`%YAML:1.0`) and one `---` document marker.
    for (;;) {
      SkipToContent();
      if (Column() == 0 && Peek() == '%') {
        while (!AtEnd() && Peek() != '\n') Advance();
        continue;
      }
      if (Column() == 0 && StartsWith("---") &&
          (IsBlank(Peek(3)) || Peek(3) == '\n' || Peek(3) == '\0')) {
        for (int i = 0; i < 3; ++i) Advance();
        SkipBlanksInLine();
        if (Peek() != '\n' && Peek() != '#' && !AtEnd()) {
          return Error(line_,
                       "the document marker `---` must stand alone on its "
                       "line");
        }
        SkipToContent();
      }
      break;
    }
    if (AtEnd()) {
      Node none;
      none.line = line_;
      return none;
    }
    if (absl::Status s = CheckIndentation(); !s.ok()) return s;
    const int64_t column = Column();
    absl::StatusOr<Node> root = ParseBlockAt();
    if (!root.ok()) return root;
    if (!AtEnd()) {
      return Error(
          line_,
          Column() == column
              ? std::string("a second top-level value (the top "
                            "level is one map)")
              : absl::StrCat("bad indentation (column ", Column(),
                             "; the top level is at column ", column, ")"));
    }
    return root;
  }

  bool AtSeqIndicator() const {
    const char n = Peek(1);
    return Peek() == '-' && (IsBlank(n) || n == '\n' || n == '\0');
  }

  // Whether the rest of the line is `key: ...` (or `key:`).
  bool AtKey() const {
    size_t i = pos_;
    if (Peek() == '"' || Peek() == '\'') {
      const char quote = Peek();
      for (++i; i < t_.size() && t_[i] != '\n' && t_[i] != quote; ++i) {
      }
      if (i >= t_.size() || t_[i] != quote) return false;
      for (++i; i < t_.size() && IsBlank(t_[i]); ++i) {
      }
      return i < t_.size() && t_[i] == ':';
    }
    for (; i < t_.size() && t_[i] != '\n'; ++i) {
      if (t_[i] == '#' && i > pos_ && IsBlank(t_[i - 1])) return false;
      if (t_[i] == ':') {
        const char n = i + 1 < t_.size() ? t_[i + 1] : '\0';
        if (IsBlank(n) || n == '\n' || n == '\0') return true;
      }
    }
    return false;
  }

  // A node in block context; pos_ at its first byte, which is the first
  // content of its line or follows `- ` on it.
  absl::StatusOr<Node> ParseBlockAt() {
    const std::string tag = ParseTag();
    absl::StatusOr<Node> n;
    if (AtSeqIndicator()) {
      n = ParseBlockSeq(Column());
    } else if (Peek() == '[' || Peek() == '{') {
      n = ParseFlow();
      if (n.ok()) {
        if (absl::Status s = ExpectLineEnd(); !s.ok()) return s;
      }
    } else if (AtKey()) {
      n = ParseBlockMap(Column());
    } else if (Peek() == '\n' || Peek() == '\0' || Peek() == '#') {
      // A tag alone on its line: the node follows on the next lines.
      const int64_t line = line_;
      SkipToContent();
      if (AtEnd() || tag.empty()) return Error(line, "a value is missing");
      if (Peek() == '!') return Error(line_, "a second tag for one value");
      n = ParseBlockAt();
    } else {
      n = ParseScalar(/*flow=*/false);
      if (n.ok()) {
        if (absl::Status s = ExpectLineEnd(); !s.ok()) return s;
      }
    }
    if (n.ok() && !tag.empty()) n->tag = tag;
    return n;
  }

  // The value after `key:` (in_map) or `-` of a block at `column`. Returns
  // with pos_ at the next content (or the end).
  absl::StatusOr<Node> ParseBlockValue(int64_t column, bool in_map) {
    SkipBlanksInLine();
    const int64_t line = line_;
    const std::string tag = ParseTag();
    absl::StatusOr<Node> n;
    if (Peek() == '\n' || Peek() == '\0' || Peek() == '#') {
      SkipToContent();
      Node none;
      none.line = line;
      if (AtEnd()) {
        n = std::move(none);
      } else if (absl::Status s = CheckIndentation(); !s.ok()) {
        return s;
      } else if (Column() > column) {
        n = ParseBlockAt();
      } else if (in_map && Column() == column && AtSeqIndicator()) {
        n = ParseBlockSeq(column);  // `key:` then `- item` below it
      } else {
        n = std::move(none);
      }
    } else if (!in_map) {
      n = ParseBlockAt();  // `- key: value`, `- - x`, `- [ 1 ]`, `- 5`
    } else if (Peek() == '[' || Peek() == '{') {
      n = ParseFlow();
      if (n.ok()) {
        if (absl::Status s = ExpectLineEnd(); !s.ok()) return s;
      }
    } else {
      n = ParseScalar(/*flow=*/false);
      if (n.ok()) {
        if (absl::Status s = ExpectLineEnd(); !s.ok()) return s;
      }
    }
    if (n.ok() && !tag.empty()) n->tag = tag;
    return n;
  }

  // pos_ at the first key, at `column`.
  absl::StatusOr<Node> ParseBlockMap(int64_t column) {
    if (absl::Status s = Enter(line_); !s.ok()) return s;
    Node map;
    map.type = Type::kMap;
    map.line = line_;
    std::unordered_set<std::string> keys;
    for (;;) {
      const int64_t key_line = line_;
      if (!AtKey()) {
        return Error(line_, absl::StrCat("a `key: value` belongs here, not ",
                                         Shown(Peek())));
      }
      std::string key;
      if (Peek() == '"' || Peek() == '\'') {
        absl::StatusOr<Node> quoted = ParseQuoted();
        if (!quoted.ok()) return quoted.status();
        key = std::move(quoted->string);
        SkipBlanksInLine();
        if (Peek() != ':') {
          return Error(line_, absl::StrCat("a `:` must follow the key '", key,
                                           "', not ", Shown(Peek())));
        }
      } else {
        const size_t start = pos_;
        for (;;) {
          const char n = Peek(1);
          if (Peek() == ':' && (IsBlank(n) || n == '\n' || n == '\0')) break;
          Advance();
        }
        key = std::string(
            absl::StripTrailingAsciiWhitespace(t_.substr(start, pos_ - start)));
      }
      Advance();  // the ':'
      absl::StatusOr<Node> value = ParseBlockValue(column, /*in_map=*/true);
      if (!value.ok()) return value.status();
      if (absl::Status s = AddMember(&map, &keys, std::move(key),
                                     *std::move(value), key_line);
          !s.ok()) {
        return s;
      }
      if (AtEnd()) break;
      if (absl::Status s = CheckIndentation(); !s.ok()) return s;
      if (Column() < column) break;
      if (Column() > column) {
        return Error(line_, absl::StrCat("bad indentation (column ", Column(),
                                         "; the map's keys are at column ",
                                         column, ")"));
      }
      if (AtSeqIndicator()) break;  // the next item of a sequence around
    }
    --depth_;
    return map;
  }

  // pos_ at the first `-`, at `column`.
  absl::StatusOr<Node> ParseBlockSeq(int64_t column) {
    if (absl::Status s = Enter(line_); !s.ok()) return s;
    Node seq;
    seq.type = Type::kSeq;
    seq.line = line_;
    for (;;) {
      Advance();  // the '-'
      absl::StatusOr<Node> item = ParseBlockValue(column, /*in_map=*/false);
      if (!item.ok()) return item.status();
      if (absl::Status s = AddItem(&seq, *std::move(item)); !s.ok()) return s;
      if (AtEnd()) break;
      if (absl::Status s = CheckIndentation(); !s.ok()) return s;
      if (Column() < column) break;
      if (Column() > column) {
        return Error(line_, absl::StrCat("bad indentation (column ", Column(),
                                         "; the sequence's `-` are at column ",
                                         column, ")"));
      }
      if (!AtSeqIndicator()) break;  // the next key of the map around
    }
    --depth_;
    return seq;
  }

  // ---- XML ----
  static bool IsNameChar(char c) {
    return absl::ascii_isalnum(c) || c == '_' || c == '-' || c == '.' ||
           c == ':';
  }
  void SkipXmlSpace() {
    while (IsBlank(Peek()) || Peek() == '\n') Advance();
  }
  // Past `end`, or an error naming `what` and the line it started on.
  absl::Status SkipPast(absl::string_view end, absl::string_view what) {
    const int64_t line = line_;
    while (!AtEnd() && !StartsWith(end)) Advance();
    if (AtEnd()) return Error(line, absl::StrCat(what, " is not closed"));
    for (size_t i = 0; i < end.size(); ++i) Advance();
    return absl::OkStatus();
  }
  // Blanks, `<?...?>` and comments.
  absl::Status SkipXmlMisc() {
    for (;;) {
      SkipXmlSpace();
      if (StartsWith("<?")) {
        if (absl::Status s = SkipPast("?>", "`<?`"); !s.ok()) return s;
      } else if (StartsWith("<!--")) {
        if (absl::Status s = SkipPast("-->", "the comment `<!--`"); !s.ok()) {
          return s;
        }
      } else if (StartsWith("<!")) {
        return Error(line_, "`<!` (DOCTYPE, CDATA) is not supported");
      } else {
        return absl::OkStatus();
      }
    }
  }
  absl::StatusOr<std::string> DecodeEntities(absl::string_view raw,
                                             int64_t line) const {
    std::string out;
    for (size_t i = 0; i < raw.size(); ++i) {
      if (raw[i] != '&') {
        out.push_back(raw[i]);
        continue;
      }
      const size_t semi = raw.find(';', i);
      const absl::string_view name = semi == absl::string_view::npos
                                         ? raw.substr(i)
                                         : raw.substr(i + 1, semi - i - 1);
      if (semi == absl::string_view::npos || name.empty() || name.size() > 8) {
        return Error(line, "a `&` that starts no entity (write `&amp;`)");
      }
      if (name == "lt") {
        out.push_back('<');
      } else if (name == "gt") {
        out.push_back('>');
      } else if (name == "amp") {
        out.push_back('&');
      } else if (name == "quot") {
        out.push_back('"');
      } else if (name == "apos") {
        out.push_back('\'');
      } else {
        return Error(line, absl::StrCat("unknown entity `&", name, ";`"));
      }
      i = semi;
    }
    return out;
  }
  absl::StatusOr<std::string> ParseXmlName() {
    const size_t start = pos_;
    while (IsNameChar(Peek())) Advance();
    if (pos_ == start) {
      return Error(line_, absl::StrCat("an element name belongs here, not ",
                                       Shown(Peek())));
    }
    return std::string(t_.substr(start, pos_ - start));
  }
  struct StartTag {
    std::string name;
    std::string tag;
    bool empty = false;  // <name/>
    int64_t line = 0;
  };
  // pos_ at `<`.
  absl::StatusOr<StartTag> ParseStartTag() {
    StartTag st;
    st.line = line_;
    Advance();
    absl::StatusOr<std::string> name = ParseXmlName();
    if (!name.ok()) return name.status();
    st.name = *std::move(name);
    for (;;) {
      SkipXmlSpace();
      if (Peek() == '>') {
        Advance();
        return st;
      }
      if (Peek() == '/' && Peek(1) == '>') {
        Advance();
        Advance();
        st.empty = true;
        return st;
      }
      if (AtEnd()) return Error(st.line, "the tag `<` is not closed");
      absl::StatusOr<std::string> attribute = ParseXmlName();
      if (!attribute.ok()) return attribute.status();
      SkipXmlSpace();
      if (Peek() != '=') {
        return Error(line_, absl::StrCat("the attribute ", *attribute,
                                         " needs `=\"value\"`"));
      }
      Advance();
      SkipXmlSpace();
      const char quote = Peek();
      if (quote != '"' && quote != '\'') {
        return Error(line_, absl::StrCat("the attribute ", *attribute,
                                         "'s value must be quoted"));
      }
      const int64_t value_line = line_;
      Advance();
      const size_t start = pos_;
      while (!AtEnd() && Peek() != quote && Peek() != '<') Advance();
      if (Peek() != quote) {
        return Error(value_line, absl::StrCat("the attribute ", *attribute,
                                              "'s value is not closed"));
      }
      absl::StatusOr<std::string> value =
          DecodeEntities(t_.substr(start, pos_ - start), value_line);
      if (!value.ok()) return value.status();
      Advance();
      if (*attribute == "type_id") st.tag = *std::move(value);
    }
  }
  // One blank-separated token of an element's text; pos_ at it.
  absl::StatusOr<Node> ParseXmlToken() {
    const int64_t line = line_;
    if (Peek() == '"') {
      const size_t start = pos_ + 1;
      Advance();
      while (!AtEnd() && Peek() != '"' && Peek() != '\n' && Peek() != '<') {
        Advance();
      }
      if (Peek() != '"') {
        return Error(line, "the quoted string is not closed on its line");
      }
      absl::StatusOr<std::string> s =
          DecodeEntities(t_.substr(start, pos_ - start), line);
      if (!s.ok()) return s.status();
      Advance();
      Node n;
      n.type = Type::kString;
      n.line = line;
      n.string = *std::move(s);
      return n;
    }
    const size_t start = pos_;
    while (!AtEnd() && !IsBlank(Peek()) && Peek() != '\n' && Peek() != '<') {
      Advance();
    }
    absl::StatusOr<std::string> s =
        DecodeEntities(t_.substr(start, pos_ - start), line);
    if (!s.ok()) return s.status();
    return Classify(*std::move(s), line);
  }
  // The content of an element whose start tag was just read, through its
  // end tag.
  absl::StatusOr<Node> ParseXmlContent(const StartTag& st) {
    if (absl::Status s = Enter(st.line); !s.ok()) return s;
    Node children;     // a map or a sequence of elements
    Node text;         // blank-separated scalars
    Node first_token;  // the text's first, kept whole (an integer stays one)
    int64_t tokens = 0;
    children.line = text.line = st.line;
    text.type = Type::kSeq;
    std::unordered_set<std::string> keys;
    for (;;) {
      if (AtEnd()) {
        return Error(st.line,
                     absl::StrCat("the element <", st.name, "> is not closed"));
      }
      const char c = Peek();
      if (IsBlank(c) || c == '\n') {
        Advance();
      } else if (StartsWith("</")) {
        Advance();
        Advance();
        absl::StatusOr<std::string> name = ParseXmlName();
        if (!name.ok()) return name.status();
        SkipXmlSpace();
        if (Peek() != '>') {
          return Error(line_, absl::StrCat("a `>` must end </", *name, ">"));
        }
        Advance();
        if (*name != st.name) {
          return Error(line_, absl::StrCat("</", *name, "> closes <", st.name,
                                           "> of line ", st.line));
        }
        break;
      } else if (StartsWith("<!--")) {
        if (absl::Status s = SkipPast("-->", "the comment `<!--`"); !s.ok()) {
          return s;
        }
      } else if (StartsWith("<?") || StartsWith("<!")) {
        return Error(line_, "`<?` or `<!` inside an element");
      } else if (c == '<') {
        absl::StatusOr<StartTag> child_tag = ParseStartTag();
        if (!child_tag.ok()) return child_tag.status();
        absl::StatusOr<Node> child;
        if (child_tag->empty) {
          child = Node{};
          child->line = child_tag->line;
        } else {
          child = ParseXmlContent(*child_tag);
        }
        if (!child.ok()) return child.status();
        if (!child_tag->tag.empty()) child->tag = child_tag->tag;
        if (tokens > 0) {
          return Error(child_tag->line, absl::StrCat("<", st.name,
                                                     "> holds both text and "
                                                     "elements"));
        }
        const bool item = child_tag->name == "_";
        const Type want = item ? Type::kSeq : Type::kMap;
        if (children.type != Type::kNone && children.type != want) {
          return Error(child_tag->line,
                       absl::StrCat("<", st.name,
                                    "> holds both <_> (sequence) "
                                    "and named (map) elements"));
        }
        children.type = want;
        absl::Status s = item ? AddItem(&children, *std::move(child))
                              : AddMember(&children, &keys, child_tag->name,
                                          *std::move(child), child_tag->line);
        if (!s.ok()) return s;
      } else {
        absl::StatusOr<Node> token = ParseXmlToken();
        if (!token.ok()) return token.status();
        if (children.type != Type::kNone) {
          return Error(token->line, absl::StrCat("<", st.name,
                                                 "> holds both text and "
                                                 "elements"));
        }
        if (++tokens == 1) first_token = *token;
        if (absl::Status s = AddItem(&text, *std::move(token)); !s.ok()) {
          return s;
        }
      }
    }
    --depth_;
    if (children.type != Type::kNone) return children;
    if (tokens == 1) return first_token;
    if (tokens > 1) return text;
    Node none;
    none.line = st.line;
    return none;
  }

  absl::StatusOr<Node> ParseXml() {
    if (absl::Status s = SkipXmlMisc(); !s.ok()) return s;
    if (Peek() != '<') {
      return Error(line_, "the <opencv_storage> element belongs here");
    }
    absl::StatusOr<StartTag> root_tag = ParseStartTag();
    if (!root_tag.ok()) return root_tag.status();
    if (root_tag->name != "opencv_storage") {
      return Error(root_tag->line,
                   absl::StrCat("the top element is <", root_tag->name,
                                ">, not <opencv_storage>"));
    }
    absl::StatusOr<Node> root = root_tag->empty ? absl::StatusOr<Node>(Node{})
                                                : ParseXmlContent(*root_tag);
    if (!root.ok()) return root;
    if (absl::Status s = SkipXmlMisc(); !s.ok()) return s;
    if (!AtEnd()) return Error(line_, "content after </opencv_storage>");
    return root;
  }

  absl::string_view t_;
  const FileStorageLimits& limits_;
  size_t pos_ = 0;
  size_t line_start_ = 0;
  int64_t line_ = 1;
  int depth_ = 0;
  int64_t nodes_ = 0;
  bool json_ = false;
};

}  // namespace

const FileStorageNode* FileStorageNode::Find(absl::string_view key) const {
  for (const auto& [k, v] : members) {
    if (k == key) return &v;
  }
  return nullptr;
}

absl::StatusOr<FileStorageNode> FileStorageParser::Parse(
    absl::string_view text, const FileStorageLimits& limits) {
  if (!limits.IsValid()) {
    return absl::InvalidArgumentError("FileStorageLimits: every bound > 0");
  }
  return Parser(text, limits).Run();
}

}  // namespace topomap::client
