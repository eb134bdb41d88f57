// libFuzzer target: the DeepMimic motion reader (datasets_tools/deepmimic.h parse_motion) against a
// small hand-written character with every joint kind, so a frame row is
// [dt, root x y z, root w x y z, chest w x y z, neck w x y z, knee angle] (17 values; toe is fixed and
// takes none). The seed corpus (tests/fuzz/corpus/deepmimic_motion/) is written for this character.
#include <cstddef>
#include <cstdint>
#include <string>

#include "datasets_tools/deepmimic.h"
#include "tests/fuzz/fuzz_common.h"

namespace dm = posebench::data::deepmimic;

namespace {

const char* const kCharacter = R"({"Skeleton": {"Joints": [
  {"ID":0,"Name":"root","Type":"none","Parent":-1,"AttachX":0,"AttachY":0,"AttachZ":0},
  {"ID":1,"Name":"chest","Type":"spherical","Parent":0,"AttachX":0,"AttachY":0.2,"AttachZ":0,
   "LimLow0":-1,"LimHigh0":1,"LimLow1":-1,"LimHigh1":1,"LimLow2":-1,"LimHigh2":1,"TorqueLim":100},
  {"ID":2,"Name":"neck","Type":"spherical","Parent":1,"AttachX":0,"AttachY":0.2,"AttachZ":0,
   "LimLow0":-1,"LimHigh0":1,"LimLow1":-1,"LimHigh1":1,"LimLow2":-1,"LimHigh2":1,"TorqueLim":50},
  {"ID":3,"Name":"knee","Type":"revolute","Parent":0,"AttachX":0,"AttachY":-0.4,"AttachZ":0.1,
   "LimLow0":-3,"LimHigh0":0,"TorqueLim":150},
  {"ID":4,"Name":"toe","Type":"fixed","Parent":3,"AttachX":0.1,"AttachY":-0.4,"AttachZ":0}]},
 "BodyDefs": [
  {"ID":0,"Name":"root","Shape":"sphere","Mass":5,"AttachX":0,"AttachY":0,"AttachZ":0,"Param0":0.2},
  {"ID":1,"Name":"chest","Shape":"box","Mass":4,"AttachX":0,"AttachY":0.1,"AttachZ":0,"Param0":0.3,"Param1":0.2,"Param2":0.2},
  {"ID":2,"Name":"neck","Shape":"sphere","Mass":1,"AttachX":0,"AttachY":0.175,"AttachZ":0,"Param0":0.2},
  {"ID":3,"Name":"knee","Shape":"capsule","Mass":2,"AttachX":0,"AttachY":-0.2,"AttachZ":0,"Param0":0.1,"Param1":0.3},
  {"ID":4,"Name":"toe","Shape":"box","Mass":0.5,"AttachX":0,"AttachY":0,"AttachZ":0,"Param0":0.1,"Param1":0.05,"Param2":0.1}]})";

const dm::Character& character() {
  static const dm::Character c = dm::parse_character(kCharacter, "fuzz_character.json");
  return c;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  dm::MotionInfo info;
  posebench::fuzz::expect_only<posebench::data::DataError>(
      [&] { dm::parse_motion(text, "fuzz_motion.txt", character(), &info); });
  return 0;
}
