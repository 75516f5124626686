#include "client/commands/console.h"

#include <cmath>
#include <fstream>
#include <iostream>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "google/protobuf/util/json_util.h"

namespace topomap::client {

std::unique_ptr<TopomapClient> Console::Connect() {
  absl::StatusOr<std::unique_ptr<TopomapClient>> c =
      TopomapClient::Create(options);
  if (!c.ok()) {
    exit_code = Fail(c.status());
    return nullptr;
  }
  return *std::move(c);
}

int Console::Fail(const absl::Status& status) const {
  std::cerr << "error: " << absl::StatusCodeToString(status.code()) << ": "
            << status.message() << "\n";
  return 1;
}

void Console::PrintJson(const google::protobuf::Message& message) const {
  std::string out;
  google::protobuf::util::JsonPrintOptions o;
  o.always_print_primitive_fields = true;
  o.preserve_proto_field_names = true;
  (void)google::protobuf::util::MessageToJsonString(message, &out, o);
  std::cout << out << "\n";
}

void Console::PrintJsonObject(const nlohmann::ordered_json& object) const {
  std::cout << JsonLine(object);
}

double Shown(double v) { return std::abs(v) < 0.0005 ? 0.0 : v; }

std::string JsonLine(const nlohmann::ordered_json& object) {
  return object.dump(/*indent=*/-1, /*indent_char=*/' ', /*ensure_ascii=*/false,
                     nlohmann::ordered_json::error_handler_t::replace) +
         "\n";
}

absl::StatusOr<std::string> ReadFileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", path));
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

absl::StatusOr<v1::PathEndpoint> ParseEndpoint(const std::string& text,
                                               const std::string& sensor_id) {
  v1::PathEndpoint e;
  absl::string_view rest = text;
  if (absl::ConsumePrefix(&rest, "place:")) {
    int64_t id = 0;
    if (!absl::SimpleAtoi(rest, &id) || id <= 0) {
      return absl::InvalidArgumentError(absl::StrCat("bad place id: ", text));
    }
    e.set_place_id(id);
  } else if (absl::ConsumePrefix(&rest, "vehicle:")) {
    if (rest.empty()) return absl::InvalidArgumentError("empty vehicle id");
    e.set_vehicle_id(std::string(rest));
  } else if (absl::ConsumePrefix(&rest, "image:")) {
    absl::StatusOr<std::string> bytes = ReadFileBytes(std::string(rest));
    if (!bytes.ok()) return bytes.status();
    v1::Observation* o = e.mutable_visual()->add_observations();
    o->set_sensor_id(sensor_id);
    o->set_image(*std::move(bytes));
  } else {
    std::vector<std::string> xy = absl::StrSplit(text, ',');
    double x = 0, y = 0;
    if (xy.size() != 2 || !absl::SimpleAtod(xy[0], &x) ||
        !absl::SimpleAtod(xy[1], &y)) {
      return absl::InvalidArgumentError(
          absl::StrCat("bad endpoint '", text,
                       "': want place:N, X,Y, vehicle:NAME or image:PATH"));
    }
    e.mutable_position()->set_x(x);
    e.mutable_position()->set_y(y);
  }
  return e;
}

const char* TrackingStateName(v1::TrackingState state) {
  switch (state) {
    case v1::TRACKING_STATE_TRACKING:
      return "tracking";
    case v1::TRACKING_STATE_COASTING:
      return "coasting";
    case v1::TRACKING_STATE_LOST:
      return "lost";
    case v1::TRACKING_STATE_RELOCALIZED:
      return "relocalised";
    default:
      return "unknown";
  }
}

}  // namespace topomap::client
