// libFuzzer target: joint-map files (datasets_tools/joint_map.h), the JSON a user writes for their own
// mocap: parsed (duplicate keys refused, every field checked) and, when valid, resolved against a
// skeleton whose joints have the CMU/Daz names (make_joint_map: every named joint must exist).
// Seeds: valid maps for that skeleton, written at start (POSEBENCH_FUZZ_SEEDS, fuzz_common.h).
#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

#include "datasets_tools/bvh.h"
#include "datasets_tools/features.h"
#include "datasets_tools/joint_map.h"
#include "tests/fuzz/fuzz_common.h"

namespace {

namespace pd = posebench::data;

const char* const kSource[] = {"hip", "chest", "neck", "head", "lShldr", "lForeArm", "lHand", "rShldr",
                               "rForeArm", "rHand", "lThigh", "lShin", "lFoot", "rThigh", "rShin", "rFoot"};

// One frame of a 16-joint chain named as kSource.
std::string chain_bvh() {
  std::string h = "HIERARCHY\nROOT hip\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n";
  for (int i = 1; i < 16; ++i)
    h += "JOINT " + std::string(kSource[i]) + "\n{\n OFFSET 0 1 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n";
  h += "End Site\n{\n OFFSET 0 1 0\n}\n";
  for (int i = 0; i < 16; ++i) h += "}\n";
  h += "MOTION\nFrames: 1\nFrame Time: 0.0333333\n";
  for (int c = 0; c < 6 + 15 * 3; ++c) h += "0 ";
  return h + "\n";
}

const pd::Skeleton& skeleton() {
  static const pd::Skeleton s = pd::parse_bvh(chain_bvh(), "chain.bvh").skeleton;
  return s;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  skeleton();
  nlohmann::json joints = nlohmann::json::object();
  for (int i = 0; i < 16; ++i) joints[std::string(pd::canonical_joint_names()[i])] = kSource[i];
  const nlohmann::json map = {{"format", "posebench-joint-map/1"}, {"units_m", 0.01}, {"joints", joints}};
  posebench::fuzz::write_seed("plain.json", map.dump(2));
  nlohmann::json full = map;
  full["skip_frames"] = 5;
  full["up_axis"] = "z";
  full["description"] = "a rig exported z-up in centimetres";
  posebench::fuzz::write_seed("full.json", full.dump());
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  posebench::fuzz::expect_only<pd::DataError>([&] {
    const pd::JointMapFile m = pd::parse_joint_map_file(text, "fuzz.json");
    pd::make_joint_map(skeleton(), m.family, "fuzz.json");
  });
  return 0;
}
