// gyroless::fileio: bounded non-blocking reads of regular files, the no-output-over-an-input
// rule, atomic outputs.
#include "gyroless/fileio/atomic_file.hpp"
#include "gyroless/fileio/guard.hpp"
#include "gyroless/fileio/read.hpp"

#include <gtest/gtest.h>

#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace gyroless::fileio {
namespace {

namespace fs = std::filesystem;

class FileIo : public ::testing::Test {
 protected:
  void SetUp() override {
    forget_inputs_for_tests();
    dir_ = fs::temp_directory_path() / ("gyroless-fileio-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
    forget_inputs_for_tests();
  }
  fs::path write(const std::string& name, const std::string& text) const {
    const fs::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << text;
    return p;
  }
  static std::string slurp(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  static FileError::Kind kind_of_failure(const fs::path& p, std::size_t max = kMaxTextFileBytes) {
    try {
      read_regular_file(p, "test file", max);
    } catch (const FileError& e) {
      EXPECT_EQ(std::string(e.what()).rfind(p.string() + ": ", 0), 0u) << e.what();
      return e.kind();
    }
    ADD_FAILURE() << p << " was read";
    return FileError::Kind::kRead;
  }
  fs::path dir_;
};

TEST_F(FileIo, ReadsARegularFileWholeAndRegistersIt) {
  const fs::path p = write("a.toml", "x = 1\n");
  const FileContents c = read_regular_file(p, "configuration file");
  EXPECT_EQ(c.text, "x = 1\n");
  EXPECT_TRUE(S_ISREG(c.info.st_mode));
  EXPECT_NE(output_problem(p), "");  // an input now
}

TEST_F(FileIo, RefusesWhatIsNotASmallRegularFile) {
  EXPECT_EQ(kind_of_failure(dir_ / "missing"), FileError::Kind::kCannotOpen);
  EXPECT_EQ(kind_of_failure(dir_), FileError::Kind::kNotRegular);
  // A FIFO nobody writes: opened without blocking, and refused (a plain open would hang).
  const fs::path fifo = dir_ / "fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_EQ(kind_of_failure(fifo), FileError::Kind::kNotRegular);
  // An endless device: refused before a byte is read (it used to end in std::bad_alloc).
  EXPECT_EQ(kind_of_failure("/dev/zero"), FileError::Kind::kNotRegular);
  // One byte over the limit.
  const fs::path big = write("big.toml", std::string(101, 'x'));
  EXPECT_EQ(kind_of_failure(big, 100), FileError::Kind::kTooLarge);
  EXPECT_EQ(read_regular_file(big, "test file", 101).text.size(), 101u);
}

TEST_F(FileIo, PermissionWarningLikeStrictModes) {
  const fs::path p = write("c.toml", "x = 1\n");
  ASSERT_EQ(::chmod(p.c_str(), 0644), 0);
  EXPECT_EQ(permission_warning(read_regular_file(p, "f").info), "");
  ASSERT_EQ(::chmod(p.c_str(), 0664), 0);
  EXPECT_EQ(permission_warning(read_regular_file(p, "f").info), "writable by its group (mode 0664)");
  ASSERT_EQ(::chmod(p.c_str(), 0666), 0);
  EXPECT_EQ(permission_warning(read_regular_file(p, "f").info),
            "writable by its group and others (mode 0666)");
  struct stat other = read_regular_file(p, "f").info;
  other.st_mode = S_IFREG | 0600;
  other.st_uid = ::geteuid() == 4242 ? 4243 : 4242;
  EXPECT_NE(permission_warning(other).find("owned by uid"), std::string::npos);
  other.st_uid = 0;
  EXPECT_EQ(permission_warning(other), "");
}

TEST_F(FileIo, NoOutputOverAnInputOrASpecialFile) {
  const fs::path in = write("in.csv", "data");
  register_input(in);
  EXPECT_NE(output_problem(in).find("it is the input " + in.string()), std::string::npos);
  // The same file under other names.
  const fs::path hard = dir_ / "hard.csv";
  fs::create_hard_link(in, hard);
  EXPECT_NE(output_problem(hard).find("(the same file)"), std::string::npos) << output_problem(hard);
  const fs::path sym = dir_ / "sym.csv";
  fs::create_symlink(in, sym);
  EXPECT_NE(output_problem(sym), "");
  EXPECT_NE(output_problem(dir_ / "." / "in.csv"), "");
  // Special files.
  const fs::path fifo = dir_ / "fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_NE(output_problem(fifo).find("it exists and is a FIFO, not a regular file"), std::string::npos);
  EXPECT_NE(output_problem("/dev/null").find("a character device"), std::string::npos);
  EXPECT_NE(output_problem(dir_).find("a directory"), std::string::npos);
  // Fine: a new file, an existing regular file that is no input.
  EXPECT_EQ(output_problem(dir_ / "new.csv"), "");
  EXPECT_EQ(output_problem(write("old.csv", "old")), "");
}

TEST_F(FileIo, AtomicFileRefusesBeforeWritingAndCommitsWhole) {
  const fs::path in = write("in.csv", "precious");
  register_input(in);
  try {
    AtomicFile f(in);
    FAIL() << "an input was opened for writing";
  } catch (const WriteError& e) {
    EXPECT_EQ(e.kind(), WriteError::Kind::kRefused);
  }
  EXPECT_EQ(slurp(in), "precious");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), fs::directory_iterator{}), 1);  // no temp
  const fs::path fifo = dir_ / "out.fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_THROW(AtomicFile{fifo}, WriteError);
  EXPECT_TRUE(fs::is_fifo(fifo));  // still a FIFO
  {
    AtomicFile f(dir_ / "out.txt");
    f.write("all ");
    f.write("of it");
    EXPECT_FALSE(fs::exists(dir_ / "out.txt"));
    f.commit();
  }
  EXPECT_EQ(slurp(dir_ / "out.txt"), "all of it");
  {
    AtomicFile f(dir_ / "dropped.txt");
    f.write("never committed");
  }
  EXPECT_FALSE(fs::exists(dir_ / "dropped.txt"));
}

}  // namespace
}  // namespace gyroless::fileio
