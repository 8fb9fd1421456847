// Tests of the input layer: delimited tables, column specs, two-stream
// alignment and atomic output files.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <iterator>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "fieldcal/io/atomic_file.h"
#include "fieldcal/io/manifest.h"
#include "fieldcal/io/recording.h"
#include "fieldcal/io/table.h"
#include "tests/testing.h"

namespace fieldcal::io {
namespace {

namespace fs = std::filesystem;

const double kTolerance = 1e-12;

// Expects an error of `code` whose message is one line containing each part.
void ExpectError(const Status& status, StatusCode code,
                 std::initializer_list<std::string> parts) {
  ASSERT_FALSE(status.ok())
      << "expected an error containing " << *parts.begin();
  EXPECT_EQ(status.code(), code) << status.message();
  EXPECT_EQ(status.message().find('\n'), std::string::npos) << status.message();
  for (const std::string& part : parts) {
    EXPECT_NE(status.message().find(part), std::string::npos)
        << "message '" << status.message() << "' lacks '" << part << "'";
  }
}

// Each test gets a fresh temporary directory to write its files in.
class IoTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = testing::MakeTempDir("io_test"); }
  void TearDown() override { fs::remove_all(dir_); }

  std::string Write(const std::string& name, const std::string& contents) {
    const std::string path = (dir_ / name).string();
    std::ofstream(path, std::ios::binary) << contents;
    return path;
  }

  fs::path dir_;
};

class DelimiterTest : public IoTest,
                      public ::testing::WithParamInterface<std::string> {};

TEST_P(DelimiterTest, ReadsHeaderAndRows) {
  const std::string d = GetParam();
  const std::string path =
      Write("t.txt", " t" + d + "mx \n0" + d + "1.5\n1" + d + "-2e3\n");
  const StatusOr<Table> table = ReadTable(path);
  ASSERT_TRUE(table.ok()) << table.status().message();
  EXPECT_EQ(table->path, path);
  EXPECT_EQ(table->header, (std::vector<std::string>{"t", "mx"}));
  EXPECT_EQ(table->width, 2u);
  EXPECT_EQ(table->values, (std::vector<double>{0, 1.5, 1, -2000}));
  EXPECT_EQ(table->line_numbers, (std::vector<int>{2, 3}));
}

INSTANTIATE_TEST_SUITE_P(Delimiters, DelimiterTest,
                         ::testing::Values(",", ";", "\t", " ", " \t  ", " , ",
                                           "; "));

TEST_F(IoTest, ReadsWithoutHeaderSkippingCommentsAndBlankLines) {
  const StatusOr<Table> table = ReadTable(Write(
      "t.txt", "# recorded 2016\n\n  # x y z\n1 2 3\r\n   \r\n4 5 6\r\n"));
  ASSERT_TRUE(table.ok()) << table.status().message();
  EXPECT_TRUE(table->header.empty());
  EXPECT_EQ(table->width, 3u);
  EXPECT_EQ(table->values, (std::vector<double>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(table->line_numbers, (std::vector<int>{4, 6}));
}

TEST_F(IoTest, CannotOpen) {
  const std::string missing = (dir_ / "missing.txt").string();
  ExpectError(ReadTable(missing).status(), StatusCode::kIoError,
              {missing + ": cannot open"});
  ExpectError(ReadTable(dir_.string()).status(), StatusCode::kIoError,
              {dir_.string() + ": cannot open"});
}

TEST_F(IoTest, EmptyAndHeaderOnly) {
  for (const std::string contents : {"", "\n\n", "# only a comment\n"}) {
    const std::string path = Write("empty.txt", contents);
    ExpectError(ReadTable(path).status(), StatusCode::kInvalidInput,
                {path + ": file is empty"});
  }
  const std::string path = Write("header.txt", "# c\nt,mx\n\n");
  ExpectError(ReadTable(path).status(), StatusCode::kInvalidInput,
              {path + ": header only, no data rows"});
}

TEST_F(IoTest, FieldNotANumber) {
  const std::string path = Write("t.csv", "t,mx,my\n0,1,2\n# c\n1,2,abc\n");
  ExpectError(ReadTable(path).status(), StatusCode::kInvalidInput,
              {path + ":4: field 3 ('my') 'abc' is not a number"});
  // On the first row under a header, a column of text.
  const std::string names = Write("names.csv", "device,mx\nHC,1\n");
  ExpectError(ReadTable(names).status(), StatusCode::kInvalidInput,
              {names + ":2: field 1 ('device') 'HC' is not a number",
               "--where device=VALUE"});
  for (const std::string field : {"1.5x", "1,5", "", "--1", "0x", "1 e3"}) {
    const std::string junk = Write("junk.txt", "1;2\n3;" + field + "\n");
    ExpectError(ReadTable(junk).status(), StatusCode::kInvalidInput,
                {junk + ":2: field 2 '", "is not a number"});
  }
}

// Named columns kept as text (survey groups, a device column); the rest
// numbers as ever, and a numeric column spec may not name a text one.
TEST_F(IoTest, TextColumnsAreKeptAsText) {
  const std::string text = "device,group,mx\nBB,free,1\nCF,,2\nBB,A,abc\n";
  ExpectError(ParseTable(text, "s.csv", {"device", "group"}).status(),
              StatusCode::kInvalidInput, {"s.csv:4: field 3 ('mx') 'abc'"});
  const StatusOr<Table> table =
      ParseTable("device,group,mx\nBB,free,1\nCF,,2\nBB,A,3\n", "s.csv",
                 {"group", "device"});
  ASSERT_TRUE(table.ok()) << table.status().message();
  EXPECT_EQ(table->text_columns, (std::vector<int>{1, 0}));
  EXPECT_EQ(table->text_field(0, 0), "free");
  EXPECT_EQ(table->text_field(1, 0), "");
  EXPECT_EQ(table->text_field(2, 1), "BB");
  EXPECT_EQ(table->row(2)[2], 3.0);
  const Table rows = table->Rows({2, 0});
  EXPECT_EQ(rows.line_numbers, (std::vector<int>{4, 2}));
  EXPECT_EQ(rows.text_field(0, 0), "A");
  EXPECT_EQ(rows.row(1)[2], 1.0);
  ExpectError(ResolveColumns(*table, "mx,group", 2, "--mag_columns").status(),
              StatusCode::kInvalidInput, {"names column 1, which holds text"});
  ExpectError(ParseTable("a,b\n1,2\n", "n.csv", {"group"}).status(),
              StatusCode::kInvalidInput, {"n.csv: no column named 'group'"});
  ExpectError(ParseTable("1,2\n3,4\n", "h.csv", {"group"}).status(),
              StatusCode::kInvalidInput, {"no column named 'group'",
                                          "no header row"});
}

TEST_F(IoTest, WrongFieldCount) {
  const std::string data = Write("d.txt", "1 2 3\n4 5\n");
  ExpectError(ReadTable(data).status(), StatusCode::kInvalidInput,
              {data + ":2: expected 3 fields, found 2"});
  const std::string header = Write("h.txt", "t mx my\n1 2 3 4\n");
  ExpectError(ReadTable(header).status(), StatusCode::kInvalidInput,
              {header + ":2: expected 3 fields, found 4"});
  const std::string trailing = Write("c.csv", "1,2\n3,4,\n");
  ExpectError(ReadTable(trailing).status(), StatusCode::kInvalidInput,
              {trailing + ":2: expected 2 fields, found 3"});
}

TEST_F(IoTest, RejectsNonFiniteValues) {
  for (const std::string value :
       {"nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e999", "-1e400"}) {
    const std::string path = Write("t.txt", "t x\n0 1\n1 " + value + "\n");
    ExpectError(ReadTable(path).status(), StatusCode::kInvalidInput,
                {path + ":3: field 2 ('x') is NaN or infinite"});
  }
  const StatusOr<Table> tiny = ReadTable(Write("tiny.txt", "1e-999 1\n"));
  ASSERT_TRUE(tiny.ok()) << tiny.status().message();
  EXPECT_EQ(tiny->values[0], 0.0);
}

TEST_F(IoTest, BinaryJunkGivesAnErrorNotACrash) {
  std::mt19937 random(42);  // seeded: keep tests repeatable
  for (int trial = 0; trial < 50; ++trial) {
    std::string junk(1 + random() % 4000, '\0');
    for (char& c : junk) c = static_cast<char>(random());
    const std::string path = Write("junk.bin", junk);
    ExpectError(ReadTable(path).status(), StatusCode::kInvalidInput, {path});
  }
  const std::string path =
      Write("nul.txt", std::string("1 2\n3 4\0junk\n", 13));
  ExpectError(ReadTable(path).status(), StatusCode::kInvalidInput,
              {path + ":2: field 2 '4?junk' is not a number"});
}

// ReadTable reads the file in blocks: lines cut by a block's end, a comment
// longer than a block and a last line without '\n' read as ParseTable reads
// the whole text, and an error far into the file names its line.
TEST_F(IoTest, ReadsInBlocksAsTheWholeText) {
  std::mt19937 random(7);  // seeded: keep tests repeatable
  std::uniform_real_distribution<double> value(-1e3, 1e3);
  std::string text = "\xEF\xBB\xBFt;mx;my\n# " + std::string(200000, 'c') + "\n";
  const int kRows = 20000;
  for (int r = 0; r < kRows; ++r) {
    text += std::to_string(r) + "; " + std::to_string(value(random)) + " ;" +
            std::to_string(value(random)) + (r % 7 ? "\n" : "\r\n");
  }
  text.pop_back();
  const StatusOr<Table> read = ReadTable(Write("blocks.csv", text));
  const StatusOr<Table> parsed = ParseTable(text, "blocks.csv");
  ASSERT_TRUE(read.ok()) << read.status().message();
  ASSERT_TRUE(parsed.ok()) << parsed.status().message();
  EXPECT_EQ(read->header, (std::vector<std::string>{"t", "mx", "my"}));
  ASSERT_EQ(read->num_rows(), static_cast<size_t>(kRows));
  EXPECT_EQ(read->values, parsed->values);
  EXPECT_EQ(read->line_numbers, parsed->line_numbers);
  EXPECT_EQ(read->line_numbers.back(), kRows + 2);
  EXPECT_EQ(read->row(kRows - 1)[0], kRows - 1);

  const std::string bad = Write("bad.csv", text + "\n1;2;x3\n");
  ExpectError(ReadTable(bad).status(), StatusCode::kInvalidInput,
              {bad + ":" + std::to_string(kRows + 3) +
               ": field 3 ('my') 'x3' is not a number"});
}

TEST_F(IoTest, ResolvesColumnsByNameAndIndex) {
  const StatusOr<Table> table =
      ReadTable(Write("t.csv", "t, mx, my, mz\n0,1,2,3\n"));
  ASSERT_TRUE(table.ok()) << table.status().message();
  const StatusOr<std::vector<int>> names =
      ResolveColumns(*table, "mz, mx,my", 3);
  ASSERT_TRUE(names.ok()) << names.status().message();
  EXPECT_EQ(*names, (std::vector<int>{3, 1, 2}));
  const StatusOr<std::vector<int>> indices = ResolveColumns(*table, "0", 1);
  ASSERT_TRUE(indices.ok()) << indices.status().message();
  EXPECT_EQ(*indices, (std::vector<int>{0}));
}

TEST_F(IoTest, ColumnSpecErrors) {
  const std::string path = Write("t.txt", "t mx my mz mx\n0 1 2 3 4\n");
  const Table table = *ReadTable(path);
  ExpectError(ResolveColumns(table, "mx,my", 3).status(),
              StatusCode::kInvalidInput, {path, "'mx,my'", "expected 3"});
  ExpectError(ResolveColumns(table, "t,my,mq", 3).status(),
              StatusCode::kInvalidInput,
              {path + ": no column named 'mq' (columns: t, mx, my, mz, mx)"});
  ExpectError(ResolveColumns(table, "1,2,5", 3).status(),
              StatusCode::kInvalidInput,
              {path, "column index 5", "out of range", "5 columns (0..4)"});
  ExpectError(ResolveColumns(table, "-1", 1).status(),
              StatusCode::kInvalidInput, {path, "column index -1"});
  ExpectError(ResolveColumns(table, "mx", 1).status(),
              StatusCode::kInvalidInput, {path, "2 columns are named 'mx'"});

  const std::string bare = Write("bare.txt", "0 1 2 3\n");
  ExpectError(
      ResolveColumns(*ReadTable(bare), "mx,my,mz", 3, "--mag_columns").status(),
      StatusCode::kInvalidInput,
      {bare + ": has no header row; give columns by 0-based index, "
              "e.g. --mag_columns 1,2,3"});
}

TEST_F(IoTest, LoadsBothSensorsFromOneFile) {
  InputOptions options;
  options.mag_path = Write("both.csv",
                           "t,mx,my,mz,ax,ay,az\n"
                           "0.0,1,2,3,4,5,6\n"
                           "# pause\n"
                           "0.1,7,8,9,10,11,12\n");
  options.time_column = "t";
  const StatusOr<Recording> recording = LoadRecording(options);
  ASSERT_TRUE(recording.ok()) << recording.status().message();
  Samples3 mag(3, 2), acc(3, 2);
  mag << 1, 7, 2, 8, 3, 9;
  acc << 4, 10, 5, 11, 6, 12;
  EXPECT_EQ(recording->mag, mag);
  EXPECT_EQ(recording->acc, acc);
  EXPECT_EQ(recording->time, Eigen::Vector2d(0.0, 0.1));
  EXPECT_EQ(recording->mag_lines, (std::vector<int>{2, 4}));
  EXPECT_EQ(recording->dropped_outside_overlap, 0);

  options.mag_path = Write("bare.txt", "1 2 3 4 5 6\n");
  options.acc_path = options.mag_path;
  options.mag_columns = "0,1,2";
  options.acc_columns = "5,4,3";
  options.time_column = "";
  const StatusOr<Recording> bare = LoadRecording(options);
  ASSERT_TRUE(bare.ok()) << bare.status().message();
  EXPECT_EQ(bare->mag, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(bare->acc, Eigen::Vector3d(6, 5, 4));
  EXPECT_EQ(bare->time.size(), 0);
}

// Accelerometer readings linear in time, so interpolation reproduces them.
Eigen::Vector3d AccAt(double t) { return Eigen::Vector3d(2 * t + 1, -t, 3); }

class TwoFileTest : public IoTest {
 protected:
  void SetUp() override {
    IoTest::SetUp();
    options_.mag_path = Write("mag.txt",
                              "t mx my mz\n"
                              "0 10 0 0\n1 11 0 0\n2 12 0 0\n"
                              "3 13 0 0\n4 14 0 0\n5 15 0 0\n");
    std::string acc = "time,ax,ay,az\n";
    for (const double t : {1.0, 1.5, 2.25, 3.0, 3.5, 4.0}) {
      const Eigen::Vector3d a = AccAt(t);
      acc += std::to_string(t) + "," + std::to_string(a.x()) + "," +
             std::to_string(a.y()) + "," + std::to_string(a.z()) + "\n";
    }
    options_.acc_path = Write("acc.csv", acc);
    options_.time_column = "0";
  }

  InputOptions options_;
};

TEST_F(TwoFileTest, InterpolatesAccAndDropsMagOutsideOverlap) {
  const StatusOr<Recording> recording = LoadRecording(options_);
  ASSERT_TRUE(recording.ok()) << recording.status().message();
  ASSERT_EQ(recording->mag.cols(), 4);
  EXPECT_EQ(recording->dropped_outside_overlap, 2);
  EXPECT_EQ(recording->mag_lines, (std::vector<int>{3, 4, 5, 6}));
  for (int i = 0; i < 4; ++i) {
    const double t = i + 1;
    EXPECT_EQ(recording->time(i), t);
    EXPECT_EQ(recording->mag(0, i), 10 + t);
    EXPECT_LT((recording->acc.col(i) - AccAt(t)).norm(), kTolerance)
        << "at t = " << t << ": " << recording->acc.col(i).transpose();
  }
}

TEST_F(TwoFileTest, RequiresTimeColumn) {
  options_.time_column = "";
  ExpectError(LoadRecording(options_).status(), StatusCode::kInvalidInput,
              {options_.mag_path, options_.acc_path, "--time_column"});
}

TEST_F(TwoFileTest, NoOverlap) {
  options_.acc_path = Write("late.txt", "t ax ay az\n6 0 0 1\n7.5 0 0 1\n");
  ExpectError(LoadRecording(options_).status(), StatusCode::kInvalidInput,
              {"no time overlap between " + options_.mag_path +
               " (0..5 s) and " + options_.acc_path + " (6..7.5 s)"});
}

// The accelerometer's clock moved by --acc_time_offset: its reading at
// magnetometer time t is the one its file stamps t - offset.
TEST_F(TwoFileTest, AccTimeOffsetShiftsTheAlignment) {
  options_.acc_time_offset = 0.5;
  const StatusOr<Recording> recording = LoadRecording(options_);
  ASSERT_TRUE(recording.ok()) << recording.status().message();
  ASSERT_EQ(recording->mag.cols(), 3);  // the span is now 1.5..4.5 s
  for (int i = 0; i < 3; ++i) {
    const double t = i + 2;
    EXPECT_EQ(recording->time(i), t);
    EXPECT_LT((recording->acc.col(i) - AccAt(t - 0.5)).norm(), kTolerance)
        << "at t = " << t;
  }
  options_.acc_path = options_.mag_path;
  ExpectError(LoadRecording(options_).status(), StatusCode::kInvalidInput,
              {"--acc_time_offset", "--acc_input"});
}

// A gyroscope of its own, on the accelerometer's clock: interpolated to the
// accelerometer's times, the accelerometer's readings outside its span
// dropped (and with them the magnetometer's outside the rest).
TEST_F(TwoFileTest, GyroscopeFileIsInterpolatedToTheAccelerometer) {
  options_.gyro_path = Write("gyro.txt",
                             "t gx gy gz\n1.25 0.25 0 -1\n3.75 2.75 0 -1\n");
  options_.gyro_columns = "gx,gy,gz";
  const StatusOr<Recording> recording = LoadRecording(options_);
  ASSERT_TRUE(recording.ok()) << recording.status().message();
  const InertialStream& inertial = recording->inertial;
  ASSERT_EQ(inertial.time.size(), 4);  // 1.5, 2.25, 3 and 3.5 s
  ASSERT_EQ(inertial.gyro.cols(), 4);
  for (int k = 0; k < 4; ++k) {
    const double t = inertial.time[k];
    EXPECT_LT((inertial.gyro.col(k) - Eigen::Vector3d(t - 1, 0, -1)).norm(),
              kTolerance)
        << "at t = " << t;
    EXPECT_LT((inertial.acc.col(k) - AccAt(t)).norm(), kTolerance);
  }
  EXPECT_EQ(recording->time, Eigen::Vector2d(2, 3));
  EXPECT_EQ(recording->dropped_outside_overlap, 4);

  options_.gyro_columns = "";
  ExpectError(LoadRecording(options_).status(), StatusCode::kInvalidInput,
              {"--gyro_input", "--gyro_columns"});
  options_.gyro_columns = "gx,gy,gz";
  InputOptions one_file = options_;  // the accelerometer has no times
  one_file.acc_path = "";
  one_file.mag_path = Write("both.txt", "t mx my mz ax ay az\n0 1 0 0 0 0 1\n");
  ExpectError(LoadRecording(one_file).status(), StatusCode::kInvalidInput,
              {"--gyro_input", "--acc_input"});
  options_.gyro_path = Write("no_rows.txt", "t gx gy gz\n");
  EXPECT_FALSE(LoadRecording(options_).ok());
  options_.gyro_columns = "gx,gy,gz";
  options_.gyro_path = Write("late_gyro.txt", "t gx gy gz\n9 0 0 0\n10 0 0 0\n");
  ExpectError(LoadRecording(options_).status(), StatusCode::kInvalidInput,
              {"no time overlap", options_.gyro_path});
}

TEST_F(TwoFileTest, RejectsNonIncreasingTimeWhenStrict) {
  options_.strict_time = true;
  options_.acc_path =
      Write("repeat.txt", "t ax ay az\n1 0 0 1\n2 0 0 1\n\n2 0 0 1\n");
  ExpectError(LoadRecording(options_).status(), StatusCode::kInvalidInput,
              {options_.acc_path + ":5: time 2 s is not after 2 s on line 3",
               "strictly increasing"});
  options_.mag_path = Write("back.txt", "t mx my mz\n1 0 0 1\n0.5 0 0 1\n");
  ExpectError(LoadRecording(options_).status(), StatusCode::kInvalidInput,
              {options_.mag_path + ":3: time 0.5 s"});
}

// By default the fewest rows go that leave the times increasing: a row
// whose time went back costs itself, a row that jumped ahead likewise, a
// repeated row one of the two; each file's count is in the note.
TEST_F(TwoFileTest, DropsTheFewestRowsOutOfTimeOrder) {
  options_.mag_path = Write("back.txt",
                            "t mx my mz\n0 10 0 0\n1 11 0 0\n0.5 99 0 0\n"
                            "2 12 0 0\n9 98 0 0\n3 13 0 0\n3 13 0 0\n"
                            "4 14 0 0\n");
  const StatusOr<Recording> recording = LoadRecording(options_);
  ASSERT_TRUE(recording.ok()) << recording.status().message();
  EXPECT_EQ(recording->dropped_time_order, 3);
  // Kept 0 1 2 3 4; 0 lies outside the accelerometer's span (1..4 s).
  EXPECT_EQ(recording->mag_lines, (std::vector<int>{3, 5, 7, 9}));
  EXPECT_EQ(recording->mag.row(0), Eigen::RowVector4d(11, 12, 13, 14));
  EXPECT_NE(recording->time_order_note.find(
                "3 rows dropped to keep the times increasing (first: " +
                options_.mag_path + ":4: time 0.5 s is not after 1 s"),
            std::string::npos)
      << recording->time_order_note;

  options_.mag_path = Write("fine.txt", "t mx my mz\n1 10 0 0\n2 11 0 0\n");
  options_.acc_path = Write("repeat.txt",
                            "t ax ay az\n1 0 0 1\n2 0 0 1\n2 0 0 1\n");
  const StatusOr<Recording> acc_repeat = LoadRecording(options_);
  ASSERT_TRUE(acc_repeat.ok()) << acc_repeat.status().message();
  EXPECT_EQ(acc_repeat->dropped_time_order, 1);
  EXPECT_EQ(acc_repeat->inertial.acc.cols(), 2);
}

TEST_F(TwoFileTest, ColumnErrorsNameTheirFile) {
  options_.acc_columns = "ax,ay,aq";
  ExpectError(LoadRecording(options_).status(), StatusCode::kInvalidInput,
              {options_.acc_path + ": no column named 'aq'"});
}

// Streams handed in from memory (the Python module) pair as the files do,
// and times that the reader would have put in order are refused, naming the
// stream and the reading.
TEST_F(TwoFileTest, StreamsFromMemoryPairAsTheFilesDo) {
  StatusOr<Streams> read = ReadStreams(options_);
  ASSERT_TRUE(read.ok()) << read.status().message();
  Streams streams;
  streams.mag.name = "mag";
  streams.mag.xyz = read->mag.xyz;
  streams.mag.time = read->mag.time;
  streams.mag.lines = {0, 1, 2, 3, 4, 5};
  streams.acc.name = "acc";
  streams.acc.xyz = read->acc.xyz;
  streams.acc.time = read->acc.time;
  streams.acc.lines = {0, 1, 2, 3, 4, 5};
  const StatusOr<Recording> from_file = LoadRecording(options_);
  const StatusOr<Recording> from_memory = PairStreams(streams);
  ASSERT_TRUE(from_memory.ok()) << from_memory.status().message();
  EXPECT_EQ(from_memory->mag, from_file->mag);
  EXPECT_EQ(from_memory->acc, from_file->acc);
  EXPECT_EQ(from_memory->time, from_file->time);
  EXPECT_EQ(from_memory->inertial.acc, from_file->inertial.acc);
  EXPECT_EQ(from_memory->dropped_outside_overlap, 2);
  EXPECT_EQ(from_memory->mag_lines, (std::vector<int>{1, 2, 3, 4}));

  Streams repeated = streams;
  repeated.acc.time[3] = repeated.acc.time[2];
  ExpectError(PairStreams(repeated).status(), StatusCode::kInvalidInput,
              {"acc: time 2.25 s (reading 3) is not after 2.25 s",
               "strictly increasing"});
  Streams infinite = streams;
  infinite.mag.time[5] = std::numeric_limits<double>::infinity();
  ExpectError(PairStreams(infinite).status(), StatusCode::kInvalidInput,
              {"mag: the time of reading 5 is not finite"});
  Streams short_times = streams;
  short_times.mag.time.conservativeResize(4);
  ExpectError(PairStreams(short_times).status(), StatusCode::kInvalidInput,
              {"mag: 4 times for 6 readings"});
  // Without accelerometer times the rows pair as they are: equal counts.
  Streams rows = streams;
  rows.acc.time.resize(0);
  rows.acc.xyz.conservativeResize(3, 5);
  ExpectError(PairStreams(rows).status(), StatusCode::kInvalidInput,
              {"mag has 6 readings and acc 5", "row by row"});
  rows.acc.xyz = rows.mag.xyz;
  const StatusOr<Recording> paired = PairStreams(rows);
  ASSERT_TRUE(paired.ok()) << paired.status().message();
  EXPECT_EQ(paired->acc, streams.mag.xyz);
  EXPECT_EQ(paired->time, streams.mag.time);
  EXPECT_EQ(paired->inertial.acc.size(), 0);
}

TEST(RealData, LoadsNexus5Pair) {
  const std::string dir =
      FIELDCAL_SOURCE_DIR "/data/nexus5/calib_mag_Nexus5_d1";
  if (!fs::is_directory(dir)) GTEST_SKIP() << dir << " not found";
  InputOptions options;
  options.mag_path = dir + "/magnetometer.txt";
  options.acc_path = dir + "/accelerometer.txt";
  options.mag_columns = "1,2,3";
  options.acc_columns = "1,2,3";
  options.time_column = "0";
  const StatusOr<Recording> recording = LoadRecording(options);
  ASSERT_TRUE(recording.ok()) << recording.status().message();
  // 1391 magnetometer rows; the last 3 come after the accelerometer's end.
  EXPECT_EQ(recording->mag.cols(), 1388);
  EXPECT_EQ(recording->acc.cols(), 1388);
  EXPECT_EQ(recording->dropped_outside_overlap, 3);
  EXPECT_EQ(recording->mag_lines.front(), 1);
  EXPECT_EQ(recording->mag_lines.back(), 1388);
  EXPECT_EQ(recording->mag.col(0),
            Eigen::Vector3d(80.60455, -91.46271, 375.7431));
  // Raw, uncalibrated norms: about gravity in m/s^2 and the field in raw units.
  const double mean_gravity = recording->acc.colwise().norm().mean();
  const double mean_field = recording->mag.colwise().norm().mean();
  EXPECT_NEAR(mean_gravity, 9.81, 1.0);
  EXPECT_GT(mean_field, 370);
  EXPECT_LT(mean_field, 470);
}

TEST_F(IoTest, WritesFileAtomically) {
  const std::string path = (dir_ / "out.json").string();
  ASSERT_TRUE(WriteFileAtomically(path, "first").ok());
  const Status status = WriteFileAtomically(path, "second\n");
  ASSERT_TRUE(status.ok()) << status.message();
  std::ifstream in(path);
  EXPECT_EQ(std::string(std::istreambuf_iterator<char>(in), {}), "second\n");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), {}), 1)
      << "a temporary file was left behind";
}

TEST_F(IoTest, AtomicWriteFailureLeavesNothing) {
  ExpectError(WriteFileAtomically("/nonexistent_dir/x", "data"),
              StatusCode::kIoError, {"/nonexistent_dir/x: cannot write: "});
  EXPECT_FALSE(fs::exists("/nonexistent_dir"));

  // The rename fails when the target is a directory; the temporary goes.
  const fs::path target = dir_ / "taken";
  fs::create_directory(target);
  ExpectError(WriteFileAtomically(target.string(), "data"),
              StatusCode::kIoError, {target.string() + ": cannot write: "});
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), {}), 1)
      << "a temporary file was left behind";
}

// A batch manifest: columns in any order, quoted cells, comments skipped,
// paths from the manifest's folder, each device's flags split at spaces.
TEST(Manifest, ReadsDevicesInOrder) {
  const StatusOr<std::vector<ManifestDevice>> devices = ParseManifest(
      "# devices of line 7\n"
      "flags,input,device,acc_input\n"
      "\n"
      "\"--mag_columns 1,2,3  --noselect_static\",a/mag.csv,a1,a/acc.csv\n"
      ",/abs/b.csv,b-2.x,\n"
      "\"say \"\"hi\"\"\",c.csv,c_3,\n",
      "lot/devices.csv");
  ASSERT_TRUE(devices.ok()) << devices.status().message();
  ASSERT_EQ(devices->size(), 3u);
  const ManifestDevice& a = (*devices)[0];
  EXPECT_EQ(a.name, "a1");
  EXPECT_EQ(a.input, "lot/a/mag.csv");
  EXPECT_EQ(a.acc_input, "lot/a/acc.csv");
  EXPECT_EQ(a.flags,
            (std::vector<std::string>{"--mag_columns", "1,2,3", "--noselect_static"}));
  EXPECT_EQ(a.line, 4);
  EXPECT_EQ((*devices)[1].input, "/abs/b.csv");
  EXPECT_EQ((*devices)[1].acc_input, "");
  EXPECT_TRUE((*devices)[1].flags.empty());
  EXPECT_EQ((*devices)[2].flags, (std::vector<std::string>{"say", "\"hi\""}));
}

TEST(Manifest, RefusesWhatItCannotRun) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"", "no header row"},
      {"device,input\n", "no devices"},
      {"device\na\n", "no column 'input'"},
      {"device,input,colour\na,x.csv,red\n", "m.csv:1: unknown column 'colour'"},
      {"device,input,device\n", "column 'device' twice"},
      {"device,input\na,x.csv,1\n", "m.csv:2: 3 cells where the header has 2"},
      {"device,input\na,\n", "device 'a' has no input"},
      {"device,input\n../a,x.csv\n", "device name '../a'"},
      {"device,input\nsummary,x.csv\n", "not be 'summary'"},
      {"device,input\n.hidden,x.csv\n", "not start with '.'"},
      {"device,input\na,x.csv\nb,y.csv\na,z.csv\n", "m.csv:4: device 'a' is also on line 2"},
      {"device,input\n\"a,x.csv\n", "m.csv:2: a quote is not closed"},
      {"device,input\n\"a\"b,x.csv\n", "text after a closing quote"},
  };
  for (const auto& [text, message] : cases) {
    const StatusOr<std::vector<ManifestDevice>> devices =
        ParseManifest(text, "m.csv");
    ASSERT_FALSE(devices.ok()) << text;
    EXPECT_EQ(devices.status().code(), StatusCode::kInvalidInput) << text;
    EXPECT_NE(devices.status().message().find(message), std::string::npos)
        << text << ": " << devices.status().message();
  }
  EXPECT_EQ(ReadManifest("/nonexistent/m.csv").status().code(),
            StatusCode::kIoError);
}

}  // namespace
}  // namespace fieldcal::io
