# Cornell / synthetic object categories -> household detector classes (`grasptk convert objects`).
#
# About 20 everyday classes, in the spirit of the household-object detector the SB-ConvNet paper
# fine-tunes (20 common household items). Cornell's z.txt names ~93 categories for ~244 objects;
# the map below covers the categories that occur there and those the synthetic generator writes
# (toolkit/synth: remote, phone, book, marker, can, cup, bottle, ball, mug, tape, triangle block,
# bracket, soap, pen, spoon, toy block, toy star, sponge). Matching is case-insensitive, ignores
# surrounding spaces and treats "_" and "-" as spaces; a category not listed falls into
# `fallback` and is counted in the manifest's warnings.
classes:
  - bottle
  - cup
  - bowl
  - plate
  - utensil
  - can
  - box
  - writing_tool
  - scissors
  - tool
  - tape
  - toy
  - ball
  - shoe
  - glasses
  - electronics
  - book
  - cleaning
  - clothing
  - container
  - other
fallback: other
map:
  # drink and kitchen
  bottle: bottle
  water bottle: bottle
  squeeze bottle: bottle
  spray bottle: cleaning
  jar: container
  cup: cup
  mug: cup
  glass: cup
  paper cup: cup
  plastic cup: cup
  bowl: bowl
  plate: plate
  dish: plate
  frying pan: utensil
  pan: utensil
  pot: container
  spoon: utensil
  fork: utensil
  knife: utensil
  spatula: utensil
  ladle: utensil
  whisk: utensil
  tongs: utensil
  chopsticks: utensil
  can: can
  soda can: can
  tin can: can
  can opener: tool
  # boxes and containers
  box: box
  food box: box
  cereal box: box
  toothpaste box: box
  tissue box: box
  cardboard box: box
  container: container
  tupperware: container
  lunch box: container
  basket: container
  bag: container
  wallet: container
  purse: container
  coin purse: container
  case: container
  glasses case: container
  pencil case: container
  # writing and office
  pen: writing_tool
  pencil: writing_tool
  marker: writing_tool
  highlighter: writing_tool
  crayon: writing_tool
  chalk: writing_tool
  paintbrush: writing_tool
  brush: cleaning
  stapler: tool
  hole punch: tool
  scissors: scissors
  ruler: tool
  eraser: toy
  tape: tape
  tape roll: tape
  duct tape: tape
  masking tape: tape
  book: book
  notebook: book
  notepad: book
  magazine: book
  folder: book
  envelope: book
  paper: book
  # tools and hardware
  screwdriver: tool
  wrench: tool
  pliers: tool
  hammer: tool
  saw: tool
  tool: tool
  bracket: tool
  clamp: tool
  lock: tool
  padlock: tool
  key: tool
  keys: tool
  carabiner: tool
  hook: tool
  chain: tool
  rope: tool
  flashlight: electronics
  # toys and sports
  toy: toy
  stuffed animal: toy
  plush toy: toy
  rubber duck: toy
  toy car: toy
  toy block: toy
  toy star: toy
  triangle block: toy
  block: toy
  lego: toy
  puzzle: toy
  doll: toy
  figurine: toy
  dinosaur: toy
  frisbee: toy
  ball: ball
  tennis ball: ball
  baseball: ball
  softball: ball
  football: ball
  golf ball: ball
  # clothing and personal
  shoe: shoe
  sandal: shoe
  high heel: shoe
  heel: shoe
  sneaker: shoe
  boot: shoe
  slipper: shoe
  flip flop: shoe
  glasses: glasses
  sunglasses: glasses
  eyeglasses: glasses
  hat: clothing
  cap: clothing
  glove: clothing
  gloves: clothing
  sock: clothing
  scarf: clothing
  belt: clothing
  tie: clothing
  watch: electronics
  bracelet: clothing
  necklace: clothing
  hair brush: cleaning
  hairbrush: cleaning
  comb: cleaning
  toothbrush: cleaning
  razor: cleaning
  lotion: bottle
  shampoo: bottle
  deodorant: bottle
  # cleaning and household
  soap: cleaning
  sponge: cleaning
  towel: cleaning
  cloth: cleaning
  rag: cleaning
  dish brush: cleaning
  scrub brush: cleaning
  duster: cleaning
  candle: other
  lighter: other
  umbrella: other
  plant: other
  flower: other
  fruit: other
  apple: other
  banana: other
  orange: other
  lemon: other
  # electronics
  remote: electronics
  remote control: electronics
  phone: electronics
  cell phone: electronics
  cellphone: electronics
  mouse: electronics
  computer mouse: electronics
  keyboard: electronics
  calculator: electronics
  headphones: electronics
  earphones: electronics
  cable: electronics
  charger: electronics
  battery: electronics
  game controller: electronics
  controller: electronics
  camera: electronics
  usb drive: electronics
  flash drive: electronics
  cd: electronics
  dvd: electronics
  speaker: electronics
