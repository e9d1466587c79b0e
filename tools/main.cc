// vgyro: command-line tool. See INTERFACES.md and README.md; the app is in cli_main.cc.
#include "cli_main.h"

int main(int argc, char** argv) { return vgyro::tools::Main(argc, argv); }
