// C3D header against the parameter section: files written by the project's writer,
// then byte-patched so that a header word (number of points, first frame, last frame)
// or a TRIAL field disagrees. The parameters are used as before; each disagreement is
// one warning that names the header field, the parameter and both values, and the
// points read are those of the unpatched file. Also: the 16-bit limits of the header
// are no disagreement, and the shared captures give no such warnings.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "c3d_test_util.h"
#include "mocap/io/c3d.h"

namespace mocap {
namespace {

using namespace c3d_test_util;  // NOLINT(build/namespaces): the shared test helpers

constexpr char kName[] = "patched.c3d";

// 3 markers, `frames` frames from frame number `first_frame`, every 5th sample not seen.
Recording MakeRecording(int first_frame, int frames) {
  Recording r({"body:A", "body:B", "body:C"}, 100.0);
  r.first_frame_number = first_frame;
  for (int f = 0; f < frames; ++f) {
    r.AddFrame(f / 100.0);
    for (int m = 0; m < 3; ++m) {
      if ((f + m) % 5 == 4) continue;
      r.SetPosition(f, m, Eigen::Vector3d(0.1 * m + 0.001 * f, 0.5 - 0.002 * f, 1.0 + 0.01 * m));
    }
  }
  return r;
}

// The bytes of `recording` as WriteC3d writes them for `processor`.
std::vector<uint8_t> Written(const Recording& recording, int processor) {
  const std::string path = ::testing::TempDir() + "/c3d_header_test_" + std::to_string(::getpid()) +
                           "_" + std::to_string(processor) + ".c3d";
  C3dWriteOptions options;
  options.processor = static_cast<C3dProcessor>(processor);
  std::string error;
  EXPECT_TRUE(WriteC3d(recording, path, options, &error)) << error;
  std::ifstream in(path, std::ios::binary);
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                             std::istreambuf_iterator<char>());
  std::remove(path.c_str());
  return bytes;
}

Recording Read(const std::vector<uint8_t>& bytes) {
  Recording r;
  std::string error;
  EXPECT_TRUE(ReadC3dFromMemory(bytes.data(), bytes.size(), kName, &r, &error)) << error;
  return r;
}

std::string AllWarnings(const Recording& recording) {
  std::string text;
  for (const std::string& warning : recording.read_warnings) text += "\n  " + warning;
  return text;
}

// The same frames, frame numbers, labels, seen samples and positions (to `tolerance_m`;
// 0: bit for bit).
void ExpectSameData(const Recording& a, const Recording& b, double tolerance_m = 0.0) {
  ASSERT_EQ(a.labels(), b.labels());
  ASSERT_EQ(a.num_frames(), b.num_frames());
  EXPECT_EQ(a.first_frame_number, b.first_frame_number);
  EXPECT_EQ(a.rate_hz(), b.rate_hz());
  for (int f = 0; f < a.num_frames(); ++f) {
    EXPECT_EQ(a.time_s(f), b.time_s(f));
    for (int m = 0; m < a.num_markers(); ++m) {
      ASSERT_EQ(a.IsSeen(f, m), b.IsSeen(f, m)) << "frame " << f << " marker " << m;
      if (a.IsSeen(f, m)) {
        EXPECT_LE((a.Position(f, m) - b.Position(f, m)).cwiseAbs().maxCoeff(), tolerance_m)
            << "frame " << f << " marker " << m;
      }
    }
  }
}

// Expects exactly these warnings, in this order, each after the file's name.
void ExpectWarnings(const Recording& r, const std::vector<std::string>& expected) {
  ASSERT_EQ(r.read_warnings.size(), expected.size()) << AllWarnings(r);
  for (size_t i = 0; i < expected.size(); ++i) {
    EXPECT_EQ(r.read_warnings[i], std::string(kName) + ": " + expected[i]);
  }
}

class C3dHeaderTest : public ::testing::TestWithParam<int> {
 protected:
  // 20 frames numbered 10..29: header words 4-5 = 10, 29; POINT:FRAMES = 20;
  // TRIAL:ACTUAL_START_FIELD = 10, ACTUAL_END_FIELD = 29.
  void SetUp() override {
    bytes_ = Written(MakeRecording(10, 20), GetParam());
    unpatched_ = Read(bytes_);
  }

  // The file with header word `word` set to `value`, read; its data must be the
  // unpatched file's.
  Recording ReadWithHeaderWord(int word, int value) {
    std::vector<uint8_t> bytes = bytes_;
    PatchHeaderWord(GetParam(), word, value, &bytes);
    Recording r = Read(bytes);
    ExpectSameData(r, unpatched_);
    return r;
  }

  std::vector<uint8_t> bytes_;
  Recording unpatched_;
};

TEST_P(C3dHeaderTest, TheWriterAgreesWithItself) {
  EXPECT_TRUE(unpatched_.read_warnings.empty()) << AllWarnings(unpatched_);
  EXPECT_EQ(unpatched_.num_frames(), 20);
  EXPECT_EQ(unpatched_.num_markers(), 3);
  EXPECT_EQ(unpatched_.first_frame_number, 10);
  ExpectSameData(unpatched_, MakeRecording(10, 20), /*tolerance_m=*/1e-7);  // float mm
}

TEST_P(C3dHeaderTest, PointCountOfTheHeaderIsReportedAndPointUsedIsUsed) {
  for (int points : {2, 7}) {
    ExpectWarnings(ReadWithHeaderWord(2, points),
                   {"header word 2 = " + std::to_string(points) +
                    " disagrees with POINT:USED = 3: POINT:USED is used"});
  }
}

TEST_P(C3dHeaderTest, FirstAndLastFrameOfTheHeaderAreReportedAndTheTrialFieldsUsed) {
  // Frames 12..31: the same count, other numbers.
  PatchHeaderWord(GetParam(), 4, 12, &bytes_);
  PatchHeaderWord(GetParam(), 5, 31, &bytes_);
  const Recording r = Read(bytes_);
  ExpectSameData(r, unpatched_);
  ExpectWarnings(r, {"header word 4 (first frame) = 12 disagrees with TRIAL:ACTUAL_START_FIELD = "
                     "10: TRIAL:ACTUAL_START_FIELD is used",
                     "header word 5 (last frame) = 31 disagrees with TRIAL:ACTUAL_END_FIELD = "
                     "29: TRIAL:ACTUAL_END_FIELD is used"});
}

TEST_P(C3dHeaderTest, FirstFrameOfTheHeaderAloneAlsoDisagreesWithPointFrames) {
  // Frames 15..29: 15 frames where POINT:FRAMES and the TRIAL fields give 20.
  ExpectWarnings(ReadWithHeaderWord(4, 15),
                 {"header words 4-5 (frames 15..29) disagree with POINT:FRAMES = 20: "
                  "POINT:FRAMES is used",
                  "header word 4 (first frame) = 15 disagrees with TRIAL:ACTUAL_START_FIELD = "
                  "10: TRIAL:ACTUAL_START_FIELD is used"});
}

TEST_P(C3dHeaderTest, LastFrameOfTheHeaderIsReportedAndPointFramesUsed) {
  // Fewer frames (10..25), and more than the file holds (10..90).
  for (int last : {25, 90}) {
    const std::string l = std::to_string(last);
    ExpectWarnings(ReadWithHeaderWord(5, last),
                   {"header words 4-5 (frames 10.." + l +
                        ") disagree with POINT:FRAMES = 20: POINT:FRAMES is used",
                    "header word 5 (last frame) = " + l +
                        " disagrees with TRIAL:ACTUAL_END_FIELD = 29: "
                        "TRIAL:ACTUAL_END_FIELD is used"});
  }
}

TEST_P(C3dHeaderTest, PointFramesIsUsedWhereTheHeaderAndTheTrialFieldsSayLess) {
  // Header and TRIAL fields agree on frames 10..25; POINT:FRAMES = 20 wins as before.
  PatchHeaderWord(GetParam(), 5, 25, &bytes_);
  PatchParameterWords("TRIAL", "ACTUAL_END_FIELD", {25, 0}, &bytes_);
  const Recording r = Read(bytes_);
  ExpectSameData(r, unpatched_);
  ExpectWarnings(r, {"header words 4-5 (frames 10..25) disagree with POINT:FRAMES = 20: "
                     "POINT:FRAMES is used"});
}

TEST_P(C3dHeaderTest, TrialFieldsThatDoNotDescribeTheFramesReadAreReportedNotUsed) {
  // TRIAL 12..25 (14 frames) against the header's and POINT:FRAMES' 20 frames from 10.
  PatchParameterWords("TRIAL", "ACTUAL_START_FIELD", {12, 0}, &bytes_);
  PatchParameterWords("TRIAL", "ACTUAL_END_FIELD", {25, 0}, &bytes_);
  const Recording r = Read(bytes_);
  ExpectSameData(r, unpatched_);
  const std::string not_used =
      "; the TRIAL fields give 14 frames, not the 20 read, and are not used (the frames are "
      "numbered from header word 4)";
  ExpectWarnings(r, {"header word 4 (first frame) = 10 disagrees with TRIAL:ACTUAL_START_FIELD = "
                     "12" +
                         not_used,
                     "header word 5 (last frame) = 29 disagrees with TRIAL:ACTUAL_END_FIELD = "
                     "25" +
                         not_used});
}

TEST_P(C3dHeaderTest, EveryDisagreementAtOnce) {
  PatchHeaderWord(GetParam(), 2, 4, &bytes_);
  PatchHeaderWord(GetParam(), 4, 1, &bytes_);
  PatchHeaderWord(GetParam(), 5, 5, &bytes_);
  const Recording r = Read(bytes_);
  ExpectSameData(r, unpatched_);
  ExpectWarnings(r, {"header word 2 = 4 disagrees with POINT:USED = 3: POINT:USED is used",
                     "header words 4-5 (frames 1..5) disagree with POINT:FRAMES = 20: "
                     "POINT:FRAMES is used",
                     "header word 4 (first frame) = 1 disagrees with TRIAL:ACTUAL_START_FIELD = "
                     "10: TRIAL:ACTUAL_START_FIELD is used",
                     "header word 5 (last frame) = 5 disagrees with TRIAL:ACTUAL_END_FIELD = "
                     "29: TRIAL:ACTUAL_END_FIELD is used"});
}

INSTANTIATE_TEST_SUITE_P(AllProcessors, C3dHeaderTest, ::testing::Values(84, 85, 86),
                         [](const ::testing::TestParamInfo<int>& info) {
                           return info.param == 84   ? std::string("Intel")
                                  : info.param == 85 ? std::string("Dec")
                                                     : std::string("Mips");
                         });

// Frame numbers past 65535 do not fit in the 16-bit header words: the writer puts
// 65535 there (the specification's compatibility note: 1..65535); no disagreement.
TEST(C3dHeaderLimitsTest, FrameNumbersPast16BitsAreNoDisagreement) {
  for (int first : {100000, 65530}) {
    std::vector<uint8_t> bytes = Written(MakeRecording(first, 20), 84);
    Recording r = Read(bytes);
    EXPECT_EQ(r.first_frame_number, first);
    EXPECT_EQ(r.num_frames(), 20);
    EXPECT_TRUE(r.read_warnings.empty()) << AllWarnings(r);
    // The compatibility range 1..65535 (65535 frames in the header, 20 stored).
    PatchHeaderWord(84, 4, 1, &bytes);
    PatchHeaderWord(84, 5, 65535, &bytes);
    const Recording patched = Read(bytes);
    ExpectSameData(patched, r);
    EXPECT_TRUE(patched.read_warnings.empty()) << AllWarnings(patched);
  }
  // Frame numbers that fit are compared, up to 65535 itself.
  std::vector<uint8_t> bytes = Written(MakeRecording(65516, 20), 84);  // 65516..65535
  EXPECT_TRUE(Read(bytes).read_warnings.empty()) << AllWarnings(Read(bytes));
  PatchHeaderWord(84, 4, 65515, &bytes);
  PatchHeaderWord(84, 5, 65534, &bytes);
  ExpectWarnings(Read(bytes), {"header word 4 (first frame) = 65515 disagrees with "
                               "TRIAL:ACTUAL_START_FIELD = 65516: TRIAL:ACTUAL_START_FIELD is used",
                               "header word 5 (last frame) = 65534 disagrees with "
                               "TRIAL:ACTUAL_END_FIELD = 65535: TRIAL:ACTUAL_END_FIELD is used"});
}

// The shared captures: header and parameters agree (Qualisys numbers its frames from
// 705 in the header, with POINT:FRAMES = 340 and no TRIAL group), nothing to report.
TEST(C3dHeaderSharedTest, SharedCapturesAgreeWithTheirHeaders) {
  for (const char* name : {"Vicon.c3d", "Qualisys.c3d", "kinematics_racing_propulsion.c3d"}) {
    Recording r;
    C3dFileInfo info;
    LOAD_SHARED_OR_SKIP(name, &r, &info);
    EXPECT_TRUE(r.read_warnings.empty()) << name << AllWarnings(r);
    EXPECT_EQ(r.first_frame_number, info.header_first_frame) << name;
    EXPECT_EQ(r.first_frame_number + r.num_frames() - 1, info.header_last_frame) << name;
    EXPECT_EQ(r.num_markers(), info.num_points) << name;
  }
}

}  // namespace
}  // namespace mocap
