-- ================================================================================================
-- svm_literal: the paper-literal SVR prediction datapath (18-bit pixels, run-time loadable model)
-- ================================================================================================
-- What it does
--   Classifies one 3x3 window of 18-bit pixel values x (any values, not only binary ones) with an
--   RBF SVR whose parameters are written at run time through a write port (bit-true with
--   harness.hw.literal_model.LiteralModel):
--     D_j = sum_i w_i (x_i - sv_ji)^2,   w_i = 1 / (2 sigma_i^2)  (one kernel width per dimension)
--     s   = bias + sum_j (+/-) ((|alpha_j| * EXP(D_j)) >> 17),   edge = (s >= 0).
--   Unlike svm_core (the binary datapath: XOR + popcount), every neuron subtracts and squares
--   18-bit values and multiplies the square by the width factor of its dimension; an adder tree
--   sums the NEURONS terms of a pass and an accumulator the passes of a machine (one machine per
--   support vector); EXP is a look-up table of 2^EXP_ADDR_BITS_c entries over the summed
--   distance rounded to steps of 2^-EXP_STEP_BITS_c (D in [0, 16); larger D reads the last
--   entry); the product with |alpha_j| is accumulated over the machines by the sign of alpha_j.
--   NEURONS neurons handle NEURONS dimensions per pass, PASSES_c = 9 / NEURONS passes a machine:
--     N#1 (NEURONS = 1): one neuron, test FIFO of 9 words, one SV memory bank of 9 words per SV;
--     N#3 (NEURONS = 3): three neurons, a shifter of 3 words per pass, three banks;
--     N#9 (NEURONS = 9): nine neurons, a register bank, nine banks (one SV per read).
--   The test FIFO / shifter / bank is one rotating register of 9 words; SV bank b holds dimension
--   p NEURONS + b of SV j at address j PASSES_c + p, read one address per pass. The width factor of
--   each neuron is selected by the pass. The pipeline (A SV read, B subtract, C square, D width
--   multiply, E adder tree + distance accumulator + EXP / alpha read, F alpha multiply,
--   G accumulator) runs across passes and machines, so one machine costs PASSES_c cycles.
--
-- Model (write port, all in the 18-bit data_i; taken on a rising edge with we_i = '1' and
-- ready_o = '1', ignored otherwise; kept through rst_i; zero after configuration)
--   addr_i(15 downto 14) region, addr_i(13 downto 0) offset:
--     "00" SV word: offset = 16 j + k, SV j < MAX_SV, dimension k = 3 r + c < 9; signed Q2.16
--     "01" alpha_j: offset = j < MAX_SV; sign (bit 17, '1' = negative) + |alpha_j| UQ5.12
--     "10" EXP table entry: offset = index < 2^EXP_ADDR_BITS_c; UQ0.17 in bits 16..0
--     "11" registers: offset 0..8 width factor w_k (UQ4.13 in bits 16..0); 9 bias (signed Q6.12);
--          10 index of the last support vector, n_sv - 1 (< MAX_SV)
--   Writes outside these ranges are ignored. A new model needs no resynthesis within these formats
--   and MAX_SV support vectors. With LOADABLE = false the core instead holds, from configuration on,
--   the model of svm_literal_model_pkg (generated from the shipped model by harness.hw.vhdl_model,
--   in these formats) and ignores the port: constants that synthesis folds into the logic.
--
-- Control: 7-state FSM, the paper's S0..S6
--   S0 S_INIT        idle, ready_o = '1' (windows and writes); Load_Test when valid_i = '1'
--   S1 S_LOAD        counters to machine 0, pass 0; Clear_Accum
--   S2 S_SQUARE      Load_Square: one pass of NEURONS dimensions per cycle, machines 0 .. n_sv - 1
--   S3 S_ADDER_EXP   pipeline drain, DRAIN_c cycles: stages A..E of the last pass (adder + EXP)
--   S4 S_ALPHA_MULT  its alpha multiply
--   S5 S_ACCUM       its accumulation
--   S6 S_BIAS_SGN    Load_AdderSGN: acc + bias and its sign into the output registers
--   In S2 the later stages work on earlier passes; their valid flags are Load_AdderEXP
--   (d_tag_r.valid), Load_AlphaMult (exp_valid_r) and Load_Accum (prod_valid_r).
--
-- Handshake
--   In: window_i is taken on the rising edge where valid_i = '1' and ready_o = '1' (only in S0).
--   Out: valid_o = '1' for one cycle with edge_o and acc_o; ready_o is '1' in that cycle too, so
--   windows offered back to back are taken every latency cycles. No output back-pressure.
--   rst_i (synchronous, active high) aborts a computation; the aborted window gives no result.
--   The model (memories and registers) is not reset.
--
-- Latency
--   n_sv PASSES_c + OVERHEAD_c cycles (OVERHEAD_c = 9), n_sv = the loaded number of support
--   vectors, from the edge that takes the window to the edge that samples valid_o = '1'; also the
--   interval between windows offered back to back: S0 1 + S1 1 + S2 n_sv PASSES_c + S3 4 +
--   S4..S6 3. With 58 support vectors: N#9 67, N#3 183, N#1 531.
--
-- Fixed-point formats (constants in svm_literal_pkg)
--   pixels x_i, support vectors    signed Q2.16 (18 bits); binary pixel 1 = 2^16
--   |x_i - sv_ji|                  UQ1.16 (17 bits): the 19-bit difference, magnitude saturated
--   square                         UQ2.16 (18 bits): 17 x 17 -> 34-bit product >> 16
--   width factor w_i               UQ4.13 (17 bits)
--   term w_i (x_i - sv_ji)^2       UQ6.16 (22 bits): 18 x 17 -> 35-bit product >> 13
--   distance D_j                   UQ10.16 (26 bits): adder tree + accumulator over passes, exact
--   EXP index                      min((D_j + 2^7) >> 8, 2^12 - 1): D rounded to 1/256
--   EXP(D)                         UQ0.17 (17 bits)
--   |alpha_j|                      UQ5.12 (17 bits), sign apart
--   product                        UQ5.12: 17 x 17 -> 34 bits >> 17
--   accumulator, bias, acc_o       signed Q(ACC_BITS-12).12, ACC_BITS = 19 + ceil(log2 MAX_SV)
--                                  (MAX_SV products of < 2^17 plus an 18-bit bias: no overflow)
--   acc_o = accumulator + bias (LiteralModel.decision); edge_o = not its sign bit.
-- ================================================================================================

library ieee;
use ieee.std_logic_1164.all;
use ieee.numeric_std.all;

package svm_literal_pkg is

  constant DIMS_c            : natural := 9;   -- pixels per window
  constant WORD_BITS_c       : natural := 18;  -- pixels, SVs, alphas, bias and write data
  constant PIX_FRAC_BITS_c   : natural := 16;  -- pixels and SVs: signed Q2.16
  constant WIDTH_BITS_c      : natural := 17;  -- width factors: UQ4.13
  constant WIDTH_FRAC_BITS_c : natural := 13;
  constant SQ_BITS_c         : natural := 18;  -- squares: UQ2.16
  constant TERM_BITS_c       : natural := 22;  -- width x square: UQ6.16
  constant DIST_BITS_c       : natural := 26;  -- distance: UQ10.16
  constant EXP_ADDR_BITS_c   : natural := 12;  -- EXP table entries: 2^12
  constant EXP_STEP_BITS_c   : natural := 8;   -- EXP index = D rounded to 2^-8
  constant EXP_BITS_c        : natural := 17;  -- EXP values: UQ0.17
  constant ALPHA_FRAC_BITS_c : natural := 12;  -- alphas (UQ5.12), products, accumulator, bias
  constant ADDR_BITS_c       : natural := 16;  -- write port address: region (2 bits) + offset
  constant MAX_SV_LIMIT_c    : natural := 1024;  -- SV index field of an SV word's offset: 10 bits
  constant REGION_SV_c       : std_logic_vector(1 downto 0) := "00";
  constant REGION_ALPHA_c    : std_logic_vector(1 downto 0) := "01";
  constant REGION_EXP_c      : std_logic_vector(1 downto 0) := "10";
  constant REGION_REG_c      : std_logic_vector(1 downto 0) := "11";
  constant REG_BIAS_c        : natural := 9;   -- register offsets 0..8: width factors
  constant REG_LAST_SV_c     : natural := 10;

  -- ceil(log2(n))
  function clog2_f(n : positive) return natural;
  -- width of the accumulator, the bias add and acc_o for MAX_SV support vectors
  function literal_acc_bits_f(max_sv : positive) return natural;

end package svm_literal_pkg;

package body svm_literal_pkg is

  function clog2_f(n : positive) return natural is
  begin
    for r in 0 to 31 loop
      if 2 ** r >= n then
        return r;
      end if;
    end loop;
    return 32;
  end function;

  function literal_acc_bits_f(max_sv : positive) return natural is
  begin
    return WORD_BITS_c + 1 + clog2_f(max_sv);
  end function;

end package body svm_literal_pkg;

library ieee;
use ieee.std_logic_1164.all;
use ieee.numeric_std.all;

use work.svm_literal_pkg.all;
use work.svm_literal_model_pkg.all;

entity svm_literal is
  generic (
    NEURONS  : natural  := 9;    -- neurons = dimensions per pass: 1 (N#1), 3 (N#3), 9 (N#9)
    MAX_SV   : positive := 128;  -- support vectors the memories hold, 1 .. MAX_SV_LIMIT_c
    LOADABLE : boolean  := true  -- false: the model of svm_literal_model_pkg, fixed; the write port is ignored
  );
  port (
    clk_i    : in  std_logic;                                         -- clock, rising edge
    rst_i    : in  std_logic;                                         -- synchronous reset, active high
    window_i : in  std_logic_vector(DIMS_c * WORD_BITS_c - 1 downto 0);  -- pixel k = 3 r + c in bits 18 k + 17 .. 18 k, Q2.16
    valid_i  : in  std_logic;                                         -- window_i is valid
    ready_o  : out std_logic;                                         -- window / write taken when '1'
    valid_o  : out std_logic;                                         -- edge_o and acc_o are valid (one cycle)
    edge_o   : out std_logic;                                         -- '1': edge (acc_o >= 0)
    acc_o    : out signed(literal_acc_bits_f(MAX_SV) - 1 downto 0);   -- accumulator + bias
    state_o  : out std_logic_vector(2 downto 0);                      -- debug: FSM state, 0..6 = S0..S6
    we_i     : in  std_logic;                                         -- write data_i to addr_i (when ready_o = '1')
    addr_i   : in  std_logic_vector(ADDR_BITS_c - 1 downto 0);        -- region & offset, see the header
    data_i   : in  std_logic_vector(WORD_BITS_c - 1 downto 0)         -- model word
  );
end entity svm_literal;

architecture rtl of svm_literal is

  -- passes per machine; fails elaboration (and synthesis) for an illegal NEURONS
  function passes_f(n : natural) return natural is
  begin
    assert n = 1 or n = 3 or n = 9
      report "svm_literal: NEURONS must be 1 (N#1), 3 (N#3) or 9 (N#9), got " & natural'image(n)
      severity failure;
    return DIMS_c / n;
  end function;

  function max_sv_f(m : positive) return positive is
  begin
    assert m <= MAX_SV_LIMIT_c
      report "svm_literal: MAX_SV must be at most " & natural'image(MAX_SV_LIMIT_c) & ", got " & natural'image(m)
      severity failure;
    return m;
  end function;

  constant PASSES_c   : natural := passes_f(NEURONS);
  constant SV_DEPTH_c : natural := max_sv_f(MAX_SV) * PASSES_c;  -- words per SV bank
  constant ACC_BITS_c : natural := literal_acc_bits_f(MAX_SV);
  constant DRAIN_c    : natural := 4;                             -- S3 cycles: stages A..E
  constant OVERHEAD_c : natural := DRAIN_c + 5;                   -- latency = n_sv * PASSES_c + OVERHEAD_c

  type state_t is (S_INIT, S_LOAD, S_SQUARE, S_ADDER_EXP, S_ALPHA_MULT, S_ACCUM, S_BIAS_SGN);

  subtype word_t is std_logic_vector(WORD_BITS_c - 1 downto 0);
  subtype mag_t is unsigned(WORD_BITS_c - 2 downto 0);  -- 17-bit magnitudes: |d|, |alpha|, EXP, product
  subtype width_t is unsigned(WIDTH_BITS_c - 1 downto 0);
  subtype sq_t is unsigned(SQ_BITS_c - 1 downto 0);
  subtype term_t is unsigned(TERM_BITS_c - 1 downto 0);
  subtype dist_t is unsigned(DIST_BITS_c - 1 downto 0);
  subtype acc_t is signed(ACC_BITS_c - 1 downto 0);
  type word_array_t is array (natural range <>) of word_t;
  type mag_array_t is array (natural range <>) of mag_t;
  type width_array_t is array (natural range <>) of width_t;
  type sq_array_t is array (natural range <>) of sq_t;
  type term_array_t is array (natural range <>) of term_t;
  type dist_array_t is array (natural range <>) of dist_t;
  type sv_bank_t is array (0 to SV_DEPTH_c - 1) of word_t;
  type alpha_mem_t is array (0 to MAX_SV - 1) of word_t;
  type exp_mem_t is array (0 to 2 ** EXP_ADDR_BITS_c - 1) of mag_t;

  -- what travels with a pass through the stages A..D
  type tag_t is record
    valid : std_logic;                    -- a pass is in this stage
    first : std_logic;                    -- first pass of its machine
    last  : std_logic;                    -- last pass of its machine
    mach  : natural range 0 to MAX_SV - 1;
  end record;
  constant NO_TAG_c : tag_t := (valid => '0', first => '0', last => '0', mach => 0);

  -- SV word offsets: dimension k (offset bits 3..0) lives in bank k mod NEURONS at pass k / NEURONS
  type dim_map_t is array (0 to 15) of natural range 0 to DIMS_c - 1;
  function dim_map_f(want_bank : boolean) return dim_map_t is
    variable map_v : dim_map_t := (others => 0);
  begin
    for k in 0 to DIMS_c - 1 loop
      if want_bank then
        map_v(k) := k mod NEURONS;
      else
        map_v(k) := k / NEURONS;
      end if;
    end loop;
    return map_v;
  end function;
  constant BANK_OF_c : dim_map_t := dim_map_f(true);
  constant PASS_OF_c : dim_map_t := dim_map_f(false);

  -- The model a core with LOADABLE = false holds from configuration on (svm_literal_model_pkg, in the
  -- write port's word formats): word i of ``words``, zero past its end and in a loadable core.
  function model_word_f(words : lit_word_array_t; i : natural) return word_t is
  begin
    if LOADABLE or i > words'high then
      return (others => '0');
    end if;
    return words(i);
  end function;

  function fixed_model_fits_f return boolean is
  begin
    assert LOADABLE or LIT_N_SV_c <= MAX_SV
      report "svm_literal: LOADABLE = false needs MAX_SV >= " & natural'image(LIT_N_SV_c) & " (the model's "
        & "support vectors), got " & natural'image(MAX_SV)
      severity failure;
    return true;
  end function;
  constant FIXED_MODEL_FITS_c : boolean := fixed_model_fits_f;

  function alpha_init_f return alpha_mem_t is
    variable m : alpha_mem_t;
  begin
    for j in m'range loop
      m(j) := model_word_f(LIT_ALPHA_c, j);
    end loop;
    return m;
  end function;

  function exp_init_f return exp_mem_t is
    variable m : exp_mem_t;
  begin
    for i in m'range loop
      m(i) := unsigned(model_word_f(LIT_EXP_c, i)(EXP_BITS_c - 1 downto 0));
    end loop;
    return m;
  end function;

  -- bank b: dimension p NEURONS + b of SV j at address j PASSES_c + p (as the write port puts it)
  function bank_init_f(b : natural) return sv_bank_t is
    variable m : sv_bank_t;
  begin
    for j in 0 to MAX_SV - 1 loop
      for p in 0 to PASSES_c - 1 loop
        m(j * PASSES_c + p) := model_word_f(LIT_SV_c, j * DIMS_c + p * NEURONS + b);
      end loop;
    end loop;
    return m;
  end function;

  function width_init_f return width_array_t is
    variable w : width_array_t(0 to DIMS_c - 1);
  begin
    for k in w'range loop
      w(k) := unsigned(model_word_f(LIT_REGS_c, k)(WIDTH_BITS_c - 1 downto 0));
    end loop;
    return w;
  end function;

  -- j * PASSES_c by shift and add (PASSES_c is 1, 3 or 9): no multiplier
  function times_passes_f(j : unsigned) return unsigned is
    variable r_v : unsigned(j'length + 3 downto 0) := resize(j, j'length + 4);
  begin
    if PASSES_c = 3 then
      r_v := r_v + shift_left(resize(j, j'length + 4), 1);
    elsif PASSES_c = 9 then
      r_v := r_v + shift_left(resize(j, j'length + 4), 3);
    end if;
    return r_v;
  end function;

  -- the adder tree: sum of the NEURONS terms of a pass, ceil(log2(NEURONS)) levels
  function tree_sum_f(t : term_array_t) return dist_t is
    variable v : dist_array_t(0 to NEURONS - 1);
  begin
    for n in 0 to NEURONS - 1 loop
      v(n) := resize(t(t'low + n), DIST_BITS_c);
    end loop;
    for s in 0 to 3 loop
      for i in 0 to NEURONS - 1 loop
        if i mod 2 ** (s + 1) = 0 and i + 2 ** s < NEURONS then
          v(i) := v(i) + v(i + 2 ** s);
        end if;
      end loop;
    end loop;
    return v(0);
  end function;

  -- FSM and counters
  signal state_r   : state_t := S_INIT;
  signal pass_r    : natural range 0 to DIMS_c - 1;      -- pass within the machine, 0 .. PASSES_c - 1
  signal mach_r    : natural range 0 to MAX_SV - 1;      -- machine = support vector
  signal sv_addr_r : natural range 0 to SV_DEPTH_c - 1;  -- SV bank address of the pass: mach * PASSES_c + pass
  signal drain_r   : natural range 0 to DRAIN_c - 1;

  -- control and status
  signal load_test, load_square, clear_accum, load_adder_sgn : std_logic;
  signal count_mach, count_accum                             : std_logic;

  -- the model
  signal width_r   : width_array_t(0 to DIMS_c - 1) := width_init_f;
  signal bias_r    : word_t                         := model_word_f(LIT_REGS_c, REG_BIAS_c);
  signal last_sv_r : natural range 0 to MAX_SV - 1 := to_integer(unsigned(model_word_f(LIT_REGS_c, REG_LAST_SV_c)));

  -- write decoding
  signal wr_en    : std_logic;
  signal wr_dim   : natural range 0 to 15;                      -- SV word: dimension k
  signal wr_sv    : unsigned(ADDR_BITS_c - 7 downto 0);         -- SV word: support vector j (10 bits)
  signal wr_sv_en : std_logic;
  signal offset   : unsigned(ADDR_BITS_c - 3 downto 0);

  -- test FIFO (N#1) / shifter (N#3) / bank (N#9): dimension of the next pass in words 0 .. NEURONS - 1
  signal test_r : word_array_t(0 to DIMS_c - 1);

  -- A: SV words read, test words and width factors of the pass
  signal a_sv_r  : word_array_t(0 to NEURONS - 1);
  signal a_x_r   : word_array_t(0 to NEURONS - 1);
  signal a_w_r   : width_array_t(0 to NEURONS - 1);
  signal a_tag_r : tag_t := NO_TAG_c;
  -- B: |x - sv|
  signal b_mag_r : mag_array_t(0 to NEURONS - 1);
  signal b_w_r   : width_array_t(0 to NEURONS - 1);
  signal b_tag_r : tag_t := NO_TAG_c;
  -- C: squares
  signal c_sq_r  : sq_array_t(0 to NEURONS - 1);
  signal c_w_r   : width_array_t(0 to NEURONS - 1);
  signal c_tag_r : tag_t := NO_TAG_c;
  -- D: width x square
  signal d_term_r : term_array_t(0 to NEURONS - 1);
  signal d_tag_r  : tag_t := NO_TAG_c;
  -- E: adder tree, distance over the passes, EXP look-up and alpha read at the last pass
  signal dist_next   : dist_t;
  signal exp_index   : natural range 0 to 2 ** EXP_ADDR_BITS_c - 1;
  signal dist_r      : dist_t;
  signal exp_r       : mag_t;
  signal alpha_r     : word_t;
  signal exp_valid_r : std_logic := '0';
  -- F: alpha multiply
  signal prod_r       : mag_t;
  signal prod_neg_r   : std_logic;
  signal prod_valid_r : std_logic := '0';
  -- G: accumulator; S6: bias + sign
  signal acc_r     : acc_t;
  signal sum_r     : acc_t;
  signal valid_o_r : std_logic := '0';

begin

  -- status
  count_mach  <= '1' when pass_r = PASSES_c - 1 else '0';
  count_accum <= '1' when mach_r = last_sv_r else '0';

  -- control
  load_test      <= '1' when state_r = S_INIT and valid_i = '1' else '0';
  clear_accum    <= '1' when state_r = S_LOAD else '0';
  load_square    <= '1' when state_r = S_SQUARE else '0';
  load_adder_sgn <= '1' when state_r = S_BIAS_SGN else '0';

  fsm : process (clk_i)
  begin
    if rising_edge(clk_i) then
      case state_r is
        when S_INIT =>
          if valid_i = '1' then
            state_r <= S_LOAD;
          end if;
        when S_LOAD =>
          state_r <= S_SQUARE;
        when S_SQUARE =>
          if count_mach = '1' and count_accum = '1' then
            state_r <= S_ADDER_EXP;
          end if;
        when S_ADDER_EXP =>
          if drain_r = DRAIN_c - 1 then
            state_r <= S_ALPHA_MULT;
          end if;
        when S_ALPHA_MULT => state_r <= S_ACCUM;
        when S_ACCUM      => state_r <= S_BIAS_SGN;
        when S_BIAS_SGN   => state_r <= S_INIT;
      end case;

      if state_r = S_LOAD then
        pass_r    <= 0;
        mach_r    <= 0;
        sv_addr_r <= 0;
      elsif load_square = '1' then
        if count_mach = '0' then
          pass_r <= pass_r + 1;
        else
          pass_r <= 0;
          if count_accum = '0' then
            mach_r <= mach_r + 1;
          end if;
        end if;
        if count_mach = '0' or count_accum = '0' then
          sv_addr_r <= sv_addr_r + 1;
        end if;
      end if;

      if state_r = S_ADDER_EXP and drain_r /= DRAIN_c - 1 then
        drain_r <= drain_r + 1;
      else
        drain_r <= 0;
      end if;

      if rst_i = '1' then  -- Reset_ALL_Regs
        state_r <= S_INIT;
      end if;
    end if;
  end process fsm;

  -- write port: decoding, model registers, alpha and EXP memories
  offset   <= unsigned(addr_i(ADDR_BITS_c - 3 downto 0));
  wr_en    <= '1' when LOADABLE and we_i = '1' and state_r = S_INIT else '0';
  wr_dim   <= to_integer(offset(3 downto 0));
  wr_sv    <= offset(offset'high downto 4);
  wr_sv_en <= '1' when wr_en = '1' and addr_i(ADDR_BITS_c - 1 downto ADDR_BITS_c - 2) = REGION_SV_c
                       and wr_dim < DIMS_c and wr_sv < MAX_SV else '0';

  model_regs : process (clk_i)
  begin
    if rising_edge(clk_i) then
      if wr_en = '1' and addr_i(ADDR_BITS_c - 1 downto ADDR_BITS_c - 2) = REGION_REG_c then
        for k in 0 to DIMS_c - 1 loop  -- static indices: GHDL 2.0 synthesis turns a dynamic one into a loop
          if offset = k then
            width_r(k) <= unsigned(data_i(WIDTH_BITS_c - 1 downto 0));
          end if;
        end loop;
        if offset = REG_BIAS_c then
          bias_r <= data_i;
        elsif offset = REG_LAST_SV_c and unsigned(data_i) < MAX_SV then
          last_sv_r <= to_integer(unsigned(data_i));
        end if;
      end if;
    end if;
  end process model_regs;

  alpha_memory : process (clk_i)
    variable alpha_mem : alpha_mem_t := alpha_init_f;
  begin
    if rising_edge(clk_i) then
      alpha_r <= alpha_mem(d_tag_r.mach);  -- E: alpha of the machine in the adder stage
      if wr_en = '1' and addr_i(ADDR_BITS_c - 1 downto ADDR_BITS_c - 2) = REGION_ALPHA_c and offset < MAX_SV then
        alpha_mem(to_integer(offset)) := data_i;
      end if;
    end if;
  end process alpha_memory;

  exp_memory : process (clk_i)
    variable exp_mem : exp_mem_t := exp_init_f;
  begin
    if rising_edge(clk_i) then
      exp_r <= exp_mem(exp_index);  -- E: EXP of the distance completed in this cycle
      if wr_en = '1' and addr_i(ADDR_BITS_c - 1 downto ADDR_BITS_c - 2) = REGION_EXP_c
         and offset < 2 ** EXP_ADDR_BITS_c then
        exp_mem(to_integer(offset)) := unsigned(data_i(EXP_BITS_c - 1 downto 0));
      end if;
    end if;
  end process exp_memory;

  -- SV memory banks; A: the words of the pass at sv_addr_r
  bank_g : for b in 0 to NEURONS - 1 generate
    sv_memory : process (clk_i)
      variable bank   : sv_bank_t := bank_init_f(b);
      variable addr_v : unsigned(wr_sv'length + 3 downto 0);
    begin
      if rising_edge(clk_i) then
        a_sv_r(b) <= bank(sv_addr_r);
        if wr_sv_en = '1' and BANK_OF_c(wr_dim) = b then
          addr_v := times_passes_f(wr_sv) + PASS_OF_c(wr_dim);
          bank(to_integer(addr_v)) := data_i;
        end if;
      end if;
    end process sv_memory;
  end generate bank_g;

  datapath : process (clk_i)
    variable diff_v : signed(WORD_BITS_c downto 0);
    variable mag_v  : unsigned(WORD_BITS_c downto 0);
    variable sq_v   : unsigned(2 * mag_t'length - 1 downto 0);
    variable term_v : unsigned(sq_t'length + width_t'length - 1 downto 0);
    variable prod_v : unsigned(2 * mag_t'length - 1 downto 0);
  begin
    if rising_edge(clk_i) then
      -- test FIFO / shifter / bank: loaded once per window, rotated by one pass
      if load_test = '1' then
        for k in 0 to DIMS_c - 1 loop
          test_r(k) <= window_i(WORD_BITS_c * k + WORD_BITS_c - 1 downto WORD_BITS_c * k);
        end loop;
      elsif load_square = '1' then
        for k in 0 to DIMS_c - 1 loop
          test_r(k) <= test_r((k + NEURONS) mod DIMS_c);
        end loop;
      end if;

      -- A (S2, Load_Square): the pass's test words and width factors (the SV words come from the banks)
      a_tag_r.valid <= load_square;
      a_tag_r.first <= '1' when pass_r = 0 else '0';
      a_tag_r.last  <= count_mach;
      a_tag_r.mach  <= mach_r;
      for n in 0 to NEURONS - 1 loop
        a_x_r(n) <= test_r(n);
        for p in 0 to PASSES_c - 1 loop
          if pass_r = p then
            a_w_r(n) <= width_r(p * NEURONS + n);
          end if;
        end loop;
      end loop;

      -- B: 19-bit difference, its magnitude saturated to 17 bits
      b_tag_r <= a_tag_r;
      b_w_r   <= a_w_r;
      for n in 0 to NEURONS - 1 loop
        diff_v := resize(signed(a_x_r(n)), WORD_BITS_c + 1) - resize(signed(a_sv_r(n)), WORD_BITS_c + 1);
        if diff_v < 0 then
          mag_v := unsigned(-diff_v);
        else
          mag_v := unsigned(diff_v);
        end if;
        if mag_v > 2 ** mag_t'length - 1 then
          b_mag_r(n) <= (others => '1');
        else
          b_mag_r(n) <= mag_v(mag_t'length - 1 downto 0);
        end if;
      end loop;

      -- C: squares, 17 x 17 unsigned, >> 16
      c_tag_r <= b_tag_r;
      c_w_r   <= b_w_r;
      for n in 0 to NEURONS - 1 loop
        sq_v      := b_mag_r(n) * b_mag_r(n);
        c_sq_r(n) <= sq_v(PIX_FRAC_BITS_c + SQ_BITS_c - 1 downto PIX_FRAC_BITS_c);
      end loop;

      -- D: width factor x square, 18 x 17 unsigned, >> 13
      d_tag_r <= c_tag_r;
      for n in 0 to NEURONS - 1 loop
        term_v      := c_sq_r(n) * c_w_r(n);
        d_term_r(n) <= term_v(WIDTH_FRAC_BITS_c + TERM_BITS_c - 1 downto WIDTH_FRAC_BITS_c);
      end loop;

      -- E (Load_AdderEXP): distance over the passes; EXP and alpha are read in the memory processes
      exp_valid_r <= d_tag_r.valid and d_tag_r.last;  -- Load_AlphaMult
      if d_tag_r.valid = '1' then
        dist_r <= dist_next;
      end if;

      -- F: 17 x 17 unsigned product, truncated by the 17 fraction bits of EXP
      prod_valid_r <= exp_valid_r;  -- Load_Accum
      prod_v       := unsigned(alpha_r(mag_t'length - 1 downto 0)) * exp_r;
      prod_r       <= prod_v(prod_v'high downto EXP_BITS_c);
      prod_neg_r   <= alpha_r(WORD_BITS_c - 1);

      -- G: accumulate by the sign of alpha
      if clear_accum = '1' then
        acc_r <= (others => '0');
      elsif prod_valid_r = '1' then
        if prod_neg_r = '1' then
          acc_r <= acc_r - signed(resize(prod_r, ACC_BITS_c));
        else
          acc_r <= acc_r + signed(resize(prod_r, ACC_BITS_c));
        end if;
      end if;

      -- S6: bias add; the sign is the decision
      valid_o_r <= load_adder_sgn;
      if load_adder_sgn = '1' then
        sum_r <= acc_r + resize(signed(bias_r), ACC_BITS_c);
      end if;

      if rst_i = '1' then  -- Reset_ALL_Regs: the pipeline's valid flags
        a_tag_r.valid <= '0';
        b_tag_r.valid <= '0';
        c_tag_r.valid <= '0';
        d_tag_r.valid <= '0';
        exp_valid_r   <= '0';
        prod_valid_r  <= '0';
        valid_o_r     <= '0';
      end if;
    end if;
  end process datapath;

  -- E: adder tree + accumulator over the passes, and the EXP index of the result
  e_adder : process (d_term_r, d_tag_r, dist_r)
    variable dist_v  : dist_t;
    variable round_v : unsigned(DIST_BITS_c downto 0);
  begin
    if d_tag_r.first = '1' then
      dist_v := tree_sum_f(d_term_r);
    else
      dist_v := dist_r + tree_sum_f(d_term_r);
    end if;
    dist_next <= dist_v;
    round_v   := resize(dist_v, DIST_BITS_c + 1) + 2 ** (PIX_FRAC_BITS_c - EXP_STEP_BITS_c - 1);
    round_v   := shift_right(round_v, PIX_FRAC_BITS_c - EXP_STEP_BITS_c);
    if round_v > 2 ** EXP_ADDR_BITS_c - 1 then
      exp_index <= 2 ** EXP_ADDR_BITS_c - 1;
    else
      exp_index <= to_integer(round_v);
    end if;
  end process e_adder;

  ready_o <= '1' when state_r = S_INIT else '0';
  valid_o <= valid_o_r;
  edge_o  <= not sum_r(sum_r'high);
  acc_o   <= sum_r;
  state_o <= std_logic_vector(to_unsigned(state_t'pos(state_r), state_o'length));

end architecture rtl;
